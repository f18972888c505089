// Jobs as JSON documents: parsed, validated, normalised and keyed by the schema of
// fields.h. Used by the coordinator (sweeps, Bob keys), the CLI and the worker, which
// turns a parsed job into training configs (worker/job/configs.h); nothing here trains.
//
// A job is one flat JSON object using the sweep file's names, e.g.
//   {"role": "alice", "game": "nav5x5", "regularizer": "action", "beta": 0.025, "seed": 1}
// Unknown fields, wrong types and out-of-range values are rejected before any training
// starts, with "SOURCE: field: reason". A Bob job carries the frozen Alice policy as
// "alice_policy" (an Alice result's "policy" object, or the whole result) or
// "alice_policy_file" (a path to such a file), or it is given one (a leased Bob).
//
// `game` is a built-in name (nav5x5, keydoor) or a path to a map file (game.h); the
// normalised job embeds the map text as "map", so a job is self-contained and its key
// depends on the map's content, not on where the file was.
#pragma once

#include <array>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "common/game/game.h"
#include "common/job/fields.h"
#include "common/job/limits.h"
#include "common/job/policy.h"
#include "nlohmann/json.hpp"

namespace tells {

struct JobSpec {
  Role role = Role::kAlice;
  GamePtr game;
  // Every field of the role as a number (fields.h: integers, numbers, booleans as 0 or 1,
  // choices as indexes), defaults filled in; the others are 0.
  std::array<double, kNumFields> values{};
  AlicePolicy alice_policy;           // Bob only
  nlohmann::ordered_json normalized;  // the job with every default filled in, in the schema's order
  std::string key;                    // sha256 of kTrainingVersion and `normalized`

  double Number(Field f) const { return values[static_cast<int>(f)]; }
  int64_t Integer(Field f) const { return static_cast<int64_t>(values[static_cast<int>(f)]); }
  bool Bool(Field f) const { return values[static_cast<int>(f)] != 0.0; }
  // The name of a choice field's value ("action").
  std::string_view Choice(Field f) const;
};

// A job's key from its normalised document (what ParseJob sets `key` to).
std::string JobKey(const nlohmann::ordered_json& normalized);

// Parses and validates a job. Relative paths inside it resolve against `base_dir`. With
// `policy`, a Bob job is given his Alice's policy (checked against the game) and must not
// carry one of its own. Errors are InvalidArgument with "SOURCE: field: reason".
absl::StatusOr<JobSpec> ParseJob(const nlohmann::json& job, std::string_view source,
                                 const std::filesystem::path& base_dir, const AlicePolicy* policy = nullptr);
absl::StatusOr<JobSpec> ParseJobText(std::string_view text, std::string_view source,
                                     const std::filesystem::path& base_dir,
                                     const AlicePolicy* policy = nullptr);
absl::StatusOr<JobSpec> ParseJobFile(const std::filesystem::path& path);

}  // namespace tells
