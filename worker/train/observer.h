// What an ideal observer learns of Alice's goal from her moves, and two Bobs that need no
// training: one told the goal, one reading her as well as anyone can (docs/model.md,
// "The ideal observer").
//
// The observer knows pi_g for every goal and the uniform goal prior rho. Her spawn and her
// moves do not depend on the goal otherwise (spawns are per role, transitions per state
// and action), so after t of her steps
//   p(g | s_0, a_0, ..., s_t) ∝ rho_g prod_{k<t} pi_g(a_k | s_k).
// From `episodes` seeded episodes of her policy, the same ones for every number:
//   bits[t]   = H(G) - mean H(G | prefix_t)  (I(G; prefix_t); a prefix stops growing
//               when she ends), p_true[t] = mean p(true goal | prefix_t), each with its
//               Monte Carlo standard error, for t = 0 .. her longest episode;
//   steps_to_90 = mean first t with p(true goal | prefix_t) >= 0.9, her episode's length
//               when that never happens (never_90 is the share of those);
//   read_before_end = the share of episodes in which the observer is sure before her
//               last step (on keydoor, before she walks through a door).
// The reference Bobs play on their own board beside each of those episodes, with Bob's
// optimal action values Q_g (value iteration, discount `gamma`; his moves never depend on
// hers) and see her prefix as a trained Bob does (her step, then his):
//   oracle: argmax_a Q_true(s, a);
//   bayes:  argmax_a sum_g p(g | her prefix) Q_g(s, a)  (QMDP),
// ties broken by draws from one seeded stream each, the same stream for both, so that
// where their values agree they move alike. Their statistics are a trained Bob's (joint.h).
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "common/game/game.h"
#include "worker/train/joint.h"

namespace tells {

struct ObserverConfig {
  uint64_t seed = 0;
  int episodes = 0;
  int max_episode_steps = 0;  // for Alice and for each Bob, as in a trained Bob's play
  double gamma = 0.0;         // the reference Bobs' discount
};

struct ObserverResult {
  std::vector<double> bits, bits_se;      // [t], t = 0 .. longest episode
  std::vector<double> p_true, p_true_se;  // [t]
  double steps_to_90 = 0.0;
  double steps_to_90_se = 0.0;
  double never_90 = 0.0;
  double read_before_end = 0.0;  // share of episodes sure (>= 0.9) before her last step
  JointStats oracle;
  JointStats bayes;
};

// The posterior over goals as one prefix of Alice's moves grows.
class GoalPosterior {
 public:
  explicit GoalPosterior(int num_goals);
  // Her action `a` in state `s`; pi is [g][s][a] over `num_states` states.
  void Observe(std::span<const double> pi, int num_states, int s, int a);
  std::span<const double> p() const { return p_; }
  double EntropyBits() const;

 private:
  std::vector<double> p_;
};

// Q_g(s, a) for Bob on his board, [g][s][a]: rewards of game.Reward, discount gamma,
// exact up to 1e-12. Terminal states are 0.
std::vector<double> BobActionValues(const Game& game, double gamma);

// REQUIRES: pi of game's shape [g][s][a]; config values in the job schema's ranges.
ObserverResult EvaluateObserver(const Game& game, std::span<const double> pi, const ObserverConfig& config);

}  // namespace tells
