// Tabular, goal-conditioned Alice trained with REINFORCE, a value baseline and optional
// information regularisation (docs/model.md; the paper's Algorithms 1 and 2).
//
// Parameters are float32, as in the authors' TensorFlow code: logits[g][s][a] and
// values[g][s]. All per-transition arithmetic is done in double and then applied by a
// dense Adam step (adam.h), one step per transition, in episode order.
//
// Determinism: the result depends only on (game, config); one Rng stream per purpose is
// derived from config.seed. No global state: any number of trainings may run in parallel.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/game/game.h"
#include "worker/train/control.h"
#include "worker/train/curves.h"

namespace tells {

enum class Regularizer { kNone, kAction, kState };
const char* RegularizerName(Regularizer r);

// The base policy pi_0(.|s) that the action information KL[pi_g(.|s) || pi_0(.|s)] is
// measured against (the action regulariser, and every Alice's training-time estimate).
// kPrior is the paper's sum_g rho(g) pi_g(a|s). kPosterior is the goal-blind observer's
// exact marginal p(a|s) = sum_g p(g|s) pi_g(a|s) (an option beside the paper's), with
// p(g|s) proportional to rho(g) p_emp(s|g) from Algorithm 2's state counts as they stand
// when the episode is rolled out; the same weights enter the rollout's KL and its updates.
enum class BasePolicy { kPrior, kPosterior };

// Every hyper-parameter of a training; the job schema (common/job/fields.h) holds their
// defaults, ranges and meanings, and worker/job/configs.h fills this in from a job.
struct AliceConfig {
  Regularizer regularizer = Regularizer::kNone;
  double beta = 0.0;  // information weight, per bit
  uint64_t seed = 0;
  int64_t steps = 0;          // step budget N
  int max_episode_steps = 0;  // episode cap (no bootstrap)
  double lr = 0.0;
  double adam_beta1 = 0.0;
  double adam_beta2 = 0.0;
  double adam_eps = 0.0;
  double gamma = 0.0;
  double value_weight = 0.0;   // loss term value_weight * (V - R)^2
  double entropy_start = 0.0;  // eta annealed log-linearly start -> end over the budget
  double entropy_end = 0.0;
  double init_std = 0.0;        // logits and values ~ N(0, init_std^2)
  bool info_in_return = false;  // add the information bonus to the reward (Algorithm 1/2)
  double iw_clip = 0.0;         // bound on the counterfactual importance-weight product
  BasePolicy base_policy = BasePolicy::kPrior;
};

struct AliceResult {
  int num_goals = 0;
  int num_states = 0;
  std::vector<float> logits;   // [g][s][a]
  std::vector<float> values;   // [g][s]
  std::vector<double> policy;  // softmax(logits), [g][s][a]
  int64_t steps_taken = 0;
  int64_t episodes = 0;
  // Last 10% of training (episodes that start at k >= 0.9 N).
  double mean_reward = 0.0;
  double mean_length = 0.0;
  double i_action_bits_est = 0.0;
  double i_state_bits_est = 0.0;
  double master_key_rate = 0.0;  // games with a master key only
  double own_key_rate = 0.0;     // games with keys only
  double clip_rate = 0.0;        // state regulariser: share of transitions whose weight was clipped
  Curves curves;                 // thinned to kMaxCurvePoints
};

// REQUIRES: config validated (job.h does this for every job).
absl::StatusOr<AliceResult> TrainAlice(const Game& game, const AliceConfig& config,
                                       const RunControl* control = nullptr);

// eta(k) = start * (end/start)^(k/(N-1)), clamped to end for k >= N-1.
double AnnealedEntropy(double start, double end, int64_t k, int64_t budget);

}  // namespace tells
