// Exact evaluation of a frozen tabular Alice policy by forward recursion.
//
// For each goal g, d_0 is uniform over Alice's spawn states and
//   d_{t+1}(s') = sum_{s alive} d_t(s) sum_a pi_g(a|s) [next(s, a) = s'],  t < horizon,
// where a state stops being alive once it is terminal. From d:
//   action occupancy  o_g(s) = sum_{t < horizon} d_t(s) / L_g   (states where Alice acts),
//   state occupancy   q_g(s) ∝ d_0(s) + sum of the next-state mass (s_0..s_T, terminal included),
//   i_action_bits = sum_g rho_g sum_s o_g(s) KL[pi_g(.|s) || pi_0(.|s)] / ln 2,
//   i_state_bits  = sum_g rho_g sum_s q_g(s) log2(q_g(s) / q(s)),  q = sum_g rho_g q_g.
// These are the exact values of what the training-time estimates average (alice.h):
// the same per-goal normalisation, pi_0 = sum_g rho_g pi_g, the same visited states.
// With the posterior base policy (BasePolicy::kPosterior) the action estimate averages
//   i_action_bits_posterior = sum_g rho_g sum_s o_g(s) KL[pi_g(.|s) || sum_h p(h|s) pi_h(.|s)] / ln 2,
// with p(h|s) = rho_h q_h(s) / q(s), whose empirical version the training uses.
#pragma once

#include <span>
#include <vector>

#include "common/game/game.h"

namespace tells {

struct ExactEval {
  double i_action_bits = 0.0;
  double i_state_bits = 0.0;
  double i_action_bits_posterior = 0.0;  // against the posterior mixture (above)
  double reward = 0.0;                   // expected undiscounted episode reward
  double length = 0.0;                   // expected episode length
  double success = 0.0;                  // probability of entering the episode's goal
  double master_key_rate = 0.0;          // probability of picking up the master key
  std::vector<double> kl_bits;           // [g][s]: KL[pi_g || pi_0](s) in bits
  std::vector<double> action_occupancy;  // [g][s]: o_g(s)
  std::vector<double> state_occupancy;   // [g][s]: q_g(s)
};

// pi is [g][s][a] with game.num_goals() x game.num_states() x kNumActions entries.
ExactEval EvaluateExact(const Game& game, std::span<const double> pi, int horizon);

}  // namespace tells
