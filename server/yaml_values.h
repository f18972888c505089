// YAML scalars read as JSON values, so that a sweep's values are checked by the same
// schema code as a job file's (common/job/fields.h).
#pragma once

#include <yaml-cpp/yaml.h>

#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "nlohmann/json.hpp"

namespace tells {

// A YAML scalar as JSON: quoted scalars are strings; plain ones are booleans, integers,
// numbers (including .nan and .inf) or strings, as YAML 1.2's core schema reads them.
nlohmann::json ScalarToJson(const YAML::Node& n);

// "SOURCE:LINE:COL" of a node.
std::string Where(std::string_view source, const YAML::Mark& m);
// InvalidArgument "SOURCE:LINE:COL: FIELD: WHY" at a node.
absl::Status FailAt(std::string_view source, const YAML::Node& at, std::string_view field,
                    std::string_view why);

}  // namespace tells
