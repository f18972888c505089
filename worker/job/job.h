// Jobs as JSON documents (DESIGN.md, "Job and result files").
//
// A job is one flat JSON object using the sweep file's names, e.g.
//   {"role": "alice", "game": "nav5x5", "regularizer": "action", "beta": 0.025, "seed": 1}
// Every hyper-parameter of SPEC.md is optional with SPEC.md's default; unknown fields,
// wrong types and out-of-range values are rejected before any training starts, with a
// message naming the field. A Bob job carries the frozen Alice policy as "alice_policy"
// (the "policy" object of an Alice result) or "alice_policy_file" (a path to an Alice
// result or policy JSON file).
//
// `game` is a built-in name (nav5x5, keydoor) or a path to a map file (game.h); the
// normalised job embeds the map text as "map", so a job is self-contained and its key
// depends on the map's content, not on where the file was.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "common/base/version.h"
#include "common/game/game.h"
#include "nlohmann/json.hpp"
#include "worker/train/alice.h"
#include "worker/train/bob.h"
#include "worker/train/control.h"

namespace tells {

// Upper bound on a job document, in bytes (a keydoor policy is ~20 kB).
inline constexpr size_t kMaxJobBytes = 8 << 20;

enum class JobRole { kAlice, kBob };

struct JobSpec {
  JobRole role = JobRole::kAlice;
  GamePtr game;
  AliceConfig alice;
  BobConfig bob;
  std::vector<double> alice_pi;       // Bob only: [g][s][a]
  std::string alice_policy_digest;    // Bob only
  nlohmann::ordered_json normalized;  // the job with every default filled in, fixed key order
  std::string key;                    // sha256 of kTrainingVersion and `normalized`
};

// A job's key from its normalised document (what ParseJob sets `key` to).
std::string JobKey(const nlohmann::ordered_json& normalized);

// Parses and validates a job. Relative paths inside it resolve against `base_dir`.
// Errors are InvalidArgument with "SOURCE: field: reason".
absl::StatusOr<JobSpec> ParseJob(const nlohmann::json& job, std::string_view source,
                                 const std::filesystem::path& base_dir);
absl::StatusOr<JobSpec> ParseJobText(std::string_view text, std::string_view source,
                                     const std::filesystem::path& base_dir);
absl::StatusOr<JobSpec> ParseJobFile(const std::filesystem::path& path);

// The policy object of an Alice result ({"game", "width", "height", "holdings", "goals",
// "actions", "pi"}) and its digest (sha256 of the canonical "pi" array).
nlohmann::ordered_json PolicyJson(const Game& game, const std::vector<double>& pi);
std::string PolicyDigest(std::string_view pi_array_dump);

// Runs the job and returns its result document (result.cc):
//   {"job": ..., "key": ..., "metrics": {...}, "curves": {...}, "policy": {...}, "digest": ...}
// written with a fixed key order and number formatting, so that equal results are equal bytes.
// The document is compact and ends with kDigestMember, 64 hex digits and `"}` (then a
// newline): the canonical form, whose digest is that of the same bytes with the digest
// member cut out, and which the coordinator reads without a DOM (server/result_doc.cc).
inline constexpr std::string_view kDigestMember = ",\"digest\":\"";
// The canonical form of a result whose compact JSON object, up to but without its closing
// brace, is `body`: body, kDigestMember, the SHA-256 of body and "}", and `"}` (no newline).
std::string SignedResult(std::string_view body);
absl::StatusOr<std::string> RunJob(const JobSpec& job, const RunControl* control = nullptr);

}  // namespace tells
