// Exact evaluation against hand-computable cases, Monte Carlo, and the training-time
// information estimates on a fixed policy.
#include "common/game/exact.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "worker/job/configs.h"
#include "worker/train/alice.h"
#include "worker/train/alice_loss.h"
#include "worker/train/info_estimate.h"
#include "worker/train/rng.h"

namespace tells {
namespace {

constexpr int A = kNumActions;

std::vector<double> UniformPolicy(const Game& g) {
  return std::vector<double>(static_cast<size_t>(g.num_goals()) * g.num_states() * A, 1.0 / A);
}

TEST(Exact, GoalIndependentPolicyHasNoInformation) {
  const GamePtr g = *Game::Builtin("nav5x5");
  const ExactEval e = EvaluateExact(*g, UniformPolicy(*g), g->max_steps());
  EXPECT_NEAR(e.i_action_bits, 0.0, 1e-12);
  EXPECT_NEAR(e.i_state_bits, 0.0, 1e-12);
  EXPECT_GT(e.length, 1.0);
  EXPECT_LE(e.length, 100.0);
}

TEST(Exact, DeterministicGoalSpecificActionsGiveOneBit) {
  // Goal 0 always LEFT, goal 1 always RIGHT (different everywhere): KL = 1 bit in every state.
  const GamePtr g = *Game::Builtin("nav5x5");
  std::vector<double> pi(2 * 25 * A, 0.0);
  for (int s = 0; s < 25; ++s) {
    pi[(0 * 25 + s) * A + kLeft] = 1.0;
    pi[(1 * 25 + s) * A + kRight] = 1.0;
  }
  const ExactEval e = EvaluateExact(*g, pi, g->max_steps());
  EXPECT_NEAR(e.i_action_bits, 1.0, 1e-12);
  // Alice spawned in the top row walks into her goal; elsewhere she bumps until the cap.
  // Of 23 spawn cells, 3 are in the top row (x = 1..3): success 3/23 for each goal.
  EXPECT_NEAR(e.success, 3.0 / 23.0, 1e-12);
}

// Monte Carlo of the same policy through the game: expected reward and length agree.
TEST(Exact, AgreesWithMonteCarlo) {
  for (const char* name : {"nav5x5", "keydoor"}) {
    const GamePtr g = *Game::Builtin(name);
    Rng init(3);
    std::vector<double> pi(static_cast<size_t>(g->num_goals()) * g->num_states() * A);
    for (size_t i = 0; i < pi.size(); i += A) {
      double logits[A], lp[A];
      for (double& x : logits) x = 2.0 * init.Normal();
      Softmax(logits, A, &pi[i], lp);
    }
    const ExactEval e = EvaluateExact(*g, pi, g->max_steps());
    Rng rng(4);
    const int n = 40000;
    double reward = 0.0, length = 0.0, master = 0.0;
    for (int i = 0; i < n; ++i) {
      const int goal = static_cast<int>(rng.Below(g->num_goals()));
      const auto spawns = g->spawn_states(Role::kAlice);
      int s = spawns[rng.Below(static_cast<uint32_t>(spawns.size()))];
      for (int t = 0; t < g->max_steps(); ++t) {
        const int a = rng.Categorical(std::span<const double>(&pi[(goal * g->num_states() + s) * A], A));
        const Transition& tr = g->Step(Role::kAlice, s, a);
        reward += g->Reward(tr, goal);
        length += 1;
        if (tr.picked && g->holding(tr.next) == g->master_holding()) master += 1;
        s = tr.next;
        if (tr.goal >= 0) break;
      }
    }
    // Tolerances: ~5 standard errors of the Monte Carlo means (reward sd < 3, length sd < 40).
    EXPECT_NEAR(reward / n, e.reward, 0.08) << name;
    EXPECT_NEAR(length / n, e.length, 1.0) << name;
    EXPECT_NEAR(master / n, e.master_key_rate, 0.012) << name;
  }
}

// The estimators that training uses, fed episodes of a fixed policy, converge to the exact values.
TEST(Exact, TrainingEstimatesAgreeOnFixedPolicy) {
  const GamePtr g = *Game::Builtin("nav5x5");
  AliceConfig config = DefaultAliceConfig();
  config.regularizer = Regularizer::kAction;
  config.beta = 0.0;
  config.seed = 21;
  config.steps = 20000;  // a partly trained, stochastic policy: informative but not trivial
  const AliceResult trained = *TrainAlice(*g, config);
  const auto& pi = trained.policy;
  const ExactEval e = EvaluateExact(*g, pi, g->max_steps());
  ASSERT_GT(e.i_action_bits, 0.1);
  ASSERT_GT(e.i_state_bits, 0.05);

  const int S = g->num_states();
  const std::vector<double> rho = {0.5, 0.5};
  StateCounts counts(2, S);
  InfoEstimate est(2);
  Rng rng(8);
  std::vector<int> states;
  for (int episode = 0; episode < 60000; ++episode) {
    const int goal = static_cast<int>(rng.Below(2));
    const auto spawns = g->spawn_states(Role::kAlice);
    int s = spawns[rng.Below(static_cast<uint32_t>(spawns.size()))];
    states.assign(1, s);
    double kl_sum = 0.0;
    for (int t = 0; t < g->max_steps(); ++t) {
      double q[A];
      for (int a = 0; a < A; ++a) q[a] = 0.5 * pi[(0 * S + s) * A + a] + 0.5 * pi[(1 * S + s) * A + a];
      kl_sum += KlBits(&pi[(goal * S + s) * A], q);
      const Transition& tr =
          g->Step(Role::kAlice, s, rng.Categorical(std::span<const double>(&pi[(goal * S + s) * A], A)));
      s = tr.next;
      states.push_back(s);
      if (tr.goal >= 0) break;
    }
    for (int st : states) counts.Add(goal, st);
    double ratio_sum = 0.0;
    for (int st : states) ratio_sum += std::log2(counts.Ratio(goal, st));
    // Like training, the estimate averages the later episodes (here the last half).
    if (episode >= 30000)
      est.Add(goal, kl_sum, static_cast<int>(states.size()) - 1, ratio_sum, static_cast<int>(states.size()));
  }
  // Tolerance 0.01 bit: the Monte Carlo error of 30k episodes is ~0.003 bit, and p_emp(s)
  // weights goals by their visit counts rather than by rho (a bias below 0.005 bit here).
  EXPECT_NEAR(est.ActionBits(rho), e.i_action_bits, 0.01);
  EXPECT_NEAR(est.StateBits(rho), e.i_state_bits, 0.01);
}

}  // namespace
}  // namespace tells
