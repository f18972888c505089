// A frozen Alice policy, pi[g][s][a] = p(a | s, g) over a game's goals, states and
// actions, as an Alice result carries it and a Bob job takes it.
//
// Its digest is the SHA-256 of the pi array as JSON text (nested arrays of numbers,
// nlohmann's shortest round-trip form): policies are stored content-addressed by it,
// and a Bob's job key depends on his Alice through it.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "common/game/game.h"
#include "nlohmann/json.hpp"

namespace tells {

struct AlicePolicy {
  std::vector<double> pi;  // [g][s][a]
  std::string digest;
};

// The policy of a JSON document: an Alice result ({"policy": ...}), a policy object
// ({"pi": ...}) or a bare pi array, checked against the game's shape and each row a
// distribution (non-negative, summing to 1 within 1e-6). The error says what is wrong,
// without the field's name ("pi[0] must have 25 states, has 24").
absl::StatusOr<AlicePolicy> ParsePolicyJson(const nlohmann::json& policy, const Game& game);
// The same checks for a policy given as numbers.
absl::Status CheckPolicyShape(const std::vector<double>& pi, const Game& game);

// The digest of pi written as JSON: nested arrays [goal][state][action] of numbers.
std::string PolicyDigest(const std::vector<double>& pi, int num_goals, int num_states);

}  // namespace tells
