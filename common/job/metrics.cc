#include "common/job/metrics.h"

#include <array>
#include <cmath>
#include <limits>

#include "common/base/strings.h"
#include "common/game/game.h"

namespace tells {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// What the job schema allows: at most 10,000 steps an episode, a bump cost of at most 1,
// a training budget of at most 1e9 steps (the last episode may run past it).
constexpr double kMaxLength = 10000;
constexpr double kMinReward = -1 - kMaxLength;  // the wrong goal after bumping every step
constexpr double kMaxSteps = 1e9 + kMaxLength;
// Information about one of at most kMaxGoals goals, in bits, with room for rounding.
const double kMaxBits = std::log2(kMaxGoals) + 1e-6;

const std::array<MetricSpec, 39>& Table() {
  static const std::array<MetricSpec, 39> table = {{
      {"mean_reward", kMinReward, 1},
      {"mean_length", 0, kMaxLength},
      {"i_action_bits", 0, kMaxBits},
      {"i_state_bits", 0, kMaxBits},
      {"i_action_bits_posterior", 0, kInf},    // against the posterior base policy: not bounded by log2 G
      {"i_action_bits_est", -kInf, kMaxBits},  // sampled estimates may come out below zero
      {"i_state_bits_est", -kInf, kMaxBits},
      {"exact_reward", kMinReward, 1},
      {"exact_length", 0, kMaxLength},
      {"exact_success", 0, 1},
      {"master_key_rate", 0, 1},
      {"exact_master_key_rate", 0, 1},
      {"own_key_rate", 0, 1},
      {"clip_rate", 0, 1},
      {"steps", 0, kMaxSteps},
      {"episodes", 0, kMaxSteps},
      {"normalized_length", 0, 1000},
      {"bob_beats_or_ties", 0, 1},
      {"alice_beats_bob", 0, 1},
      {"bob_reward", kMinReward, 1},
      {"bob_length", 0, kMaxLength},
      {"alice_reward", kMinReward, 1},
      {"alice_length", 0, kMaxLength},
      // An observer's: its readings of Alice and its two reference Bobs.
      {"observer_bits_end", 0, kMaxBits},
      {"observer_steps_to_90", 0, kMaxLength},
      {"observer_steps_to_90_se", 0, kMaxLength},
      {"observer_never_90", 0, 1},
      {"observer_read_before_end", 0, 1},
      {"oracle_normalized_length", 0, 1000},
      {"oracle_bob_beats_or_ties", 0, 1},
      {"oracle_alice_beats_bob", 0, 1},
      {"oracle_bob_length", 0, kMaxLength},
      {"oracle_bob_reward", kMinReward, 1},
      {"bayes_normalized_length", 0, 1000},
      {"bayes_bob_beats_or_ties", 0, 1},
      {"bayes_alice_beats_bob", 0, 1},
      {"bayes_bob_length", 0, kMaxLength},
      {"bayes_bob_reward", kMinReward, 1},
      {"bayes_over_oracle", 0, 1e6},
  }};
  return table;
}

}  // namespace

std::span<const MetricSpec> MetricSpecs() { return Table(); }

absl::Status CheckMetric(std::string_view name, double value) {
  for (const MetricSpec& m : Table()) {
    if (m.name != name) continue;
    if (!std::isfinite(value)) return absl::InvalidArgumentError(Cat("metric ", name, " is not finite"));
    if (value < m.min || value > m.max) {
      return absl::InvalidArgumentError(Cat("metric ", name, " is ", ShortestNumber(value),
                                            ", outside its range [", ShortestNumber(m.min), ", ",
                                            ShortestNumber(m.max), "]"));
    }
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(Cat("metric '", name, "' is not one a job reports"));
}

}  // namespace tells
