// A worker's result, checked (common/job/result.h's CheckResult) and put in the form the
// store keeps, outside the scheduler's lock: what a completion carries into it.
#pragma once

#include <map>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "tells/v1/result.pb.h"

namespace tells {

struct CheckedResult {
  std::string key;
  std::string digest;
  std::map<std::string, double> metrics;
  std::string curves;  // a serialized v1::Curves
  std::string policy;  // a serialized v1::Policy; empty for a Bob
  std::string policy_digest;
};

// Errors: InvalidArgument naming what is wrong (a key other than `claimed_key` among
// them), DataLoss for a digest that does not match.
absl::StatusOr<CheckedResult> CheckCompletedResult(v1::Result result, std::string_view claimed_key);

}  // namespace tells
