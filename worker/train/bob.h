// Bob: goal-blind, trained with REINFORCE and a value baseline against a frozen Alice
// (docs/model.md), then evaluated on fresh joint episodes.
//
// A joint step: Alice acts first (while not done), then Bob, whose GRU reads Alice's state
// and action of this step (her terminal state and STAY once she is done). Bob's policy at
// step t depends only on Alice's prefix up to t. After each of Bob's episodes, one dense
// Adam step per transition, in order, each recomputing the GRU prefix with the parameters
// as already updated and back-propagating through it.
//
// Determinism: the result depends only on (game, alice policy, config); Rng streams are
// derived from config.seed (1: init, 2: training episodes, 3: evaluation).
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "absl/status/statusor.h"
#include "common/game/game.h"
#include "worker/train/control.h"
#include "worker/train/curves.h"
#include "worker/train/joint.h"

namespace tells {

// Every hyper-parameter of a training; the job schema (common/job/fields.h) holds their
// defaults, ranges and meanings, and worker/job/configs.h fills this in from a job.
struct BobConfig {
  uint64_t seed = 0;
  int64_t steps = 0;
  int max_episode_steps = 0;
  double lr = 0.0;
  double adam_beta1 = 0.0;
  double adam_beta2 = 0.0;
  double adam_eps = 0.0;
  double gamma = 0.0;
  double value_weight = 0.0;
  double entropy_start = 0.0;
  double entropy_end = 0.0;
  int hidden = 0;
  int eval_episodes = 0;
  int length_window = 500;  // running-mean windows of the curves (the paper's)
  int win_window = 1000;
};

struct BobResult {
  int64_t steps_taken = 0;
  int64_t episodes = 0;
  JointStats eval;  // fresh episodes, frozen Alice and frozen Bob
  std::vector<float> params;
  Curves curves;  // running means (paper's windows), thinned
};

// alice_pi is [g][s][a] over game.num_goals() x game.num_states() x kNumActions.
// REQUIRES: config validated and alice_pi of that shape (job.h checks both).
absl::StatusOr<BobResult> TrainBob(const Game& game, std::span<const double> alice_pi,
                                   const BobConfig& config, const RunControl* control = nullptr);

}  // namespace tells
