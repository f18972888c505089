// The job schema: every field a job can have, each described once. Job parsing and
// validation (job.h), sweep expansion (server/sweep.cc), the worker's training configs
// (worker/job/configs.cc) and `tells fields` (the listing in docs/cli.md) all read it.
//
// A job is one flat JSON object of these fields. Every field but role and game is
// optional, with the default given here; the normalised job (what a job's key hashes)
// holds every field of its role in the order of this table, defaults filled in.
#pragma once

#include <array>
#include <span>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "common/game/role.h"
#include "nlohmann/json.hpp"

namespace tells {

// In the table's order, which is the normalised job's.
enum class Field : int {
  kRole,
  kGame,
  kMap,
  kSeed,
  kRegularizer,
  kBeta,
  kAlicePolicyDigest,
  kSteps,
  kMaxEpisodeSteps,
  kLr,
  kAdamBeta1,
  kAdamBeta2,
  kAdamEps,
  kGamma,
  kValueWeight,
  kEntropyStart,
  kEntropyEnd,
  kInitStd,
  kInfoInReturn,
  kIwClip,
  kBasePolicy,
  kHidden,
  kEvalEpisodes,
  kAlicePolicy,
  kAlicePolicyFile,
};
inline constexpr int kNumFields = static_cast<int>(Field::kAlicePolicyFile) + 1;

enum class FieldType { kText, kChoice, kInteger, kNumber, kBool, kPolicy };

// How a field enters the normalised job.
enum class Normal {
  kAlways,         // with its value or its default
  kUnlessDefault,  // only when set to something else (added after keys existed without it)
  kWhenCustom,     // the map: only for a game that is not built in as it stands
  kDerived,        // computed, never given: the digest of a Bob's Alice policy
  kNever,          // input only: replaced by what is derived from it
};

struct FieldSpec {
  Field field;
  std::string_view name;
  bool alice;  // which roles have the field
  bool bob;
  bool observer;
  FieldType type;
  Normal normal;
  bool in_sweep;  // a sweep's alice: or bob: section may set it (a grid axis when a list)
  // kInteger, kNumber, kBool (0 or 1): the default for each role (an observer's is Bob's:
  // it plays reference Bobs); kChoice: an index into choices. default_from_game: the
  // game's own value (its map's max_steps) instead.
  double alice_default;
  double bob_default;
  bool default_from_game;
  bool required;
  double lo;  // kInteger, kNumber: the range [lo, hi], or (lo, hi] with lo_open
  double hi;
  bool lo_open;
  std::span<const std::string_view> choices;
  std::string_view meaning;
};

// The table, indexed by Field.
std::span<const FieldSpec> JobFields();
const FieldSpec& FieldOf(Field f);
// The field of that name, or nullptr.
const FieldSpec* FindField(std::string_view name);
inline bool HasField(const FieldSpec& f, Role r) {
  return r == Role::kAlice ? f.alice : (r == Role::kBob ? f.bob : f.observer);
}
inline double DefaultValue(const FieldSpec& f, Role r) {
  return r == Role::kAlice ? f.alice_default : f.bob_default;
}

// Reads one value of a field from JSON, checking type and range: the value as a double
// (an integer, a number, 0 or 1 for a boolean, the choice's index), or why not
// ("must be in [1, 1000000000], got -5"). REQUIRES: f.type is not kText or kPolicy.
absl::StatusOr<double> ReadFieldValue(const FieldSpec& f, const nlohmann::json& value);
// The value as the normalised job writes it (an integer, a number, a boolean, a name).
nlohmann::ordered_json FieldJson(const FieldSpec& f, double value);
// The default for a role as text ("100000", "the game's (100 for both paper games)").
std::string DefaultText(const FieldSpec& f, Role role);
std::string RangeText(const FieldSpec& f);
std::string_view TypeName(FieldType t);

// The names of a role's fields that a sweep section may set, in table order.
std::vector<std::string> SweepFieldNames(Role role);

}  // namespace tells
