// Alice trained with the paper's settings (docs/model.md) on nav5x5 over fixed seeds.
#include "worker/train/alice.h"
#include "worker/job/configs.h"

#include <gtest/gtest.h>

#include <map>

#include "common/game/exact.h"

namespace tells {
namespace {

struct Summary {
  double info = 0.0;        // mean exact information of the regulariser's kind
  double min_reward = 1e9;  // worst exact expected reward
  double max_clip = 0.0;
};

Summary TrainSeeds(Regularizer reg, double beta, int seeds) {
  const GamePtr g = *Game::Builtin("nav5x5");
  Summary out;
  for (int seed = 1; seed <= seeds; ++seed) {
    AliceConfig c = DefaultAliceConfig();  // the defaults: 100k steps, lr 2.5e-2, gamma 0.8, eta 0.5 -> 0.005
    c.regularizer = reg;
    c.beta = beta;
    c.seed = static_cast<uint64_t>(seed);
    const AliceResult r = *TrainAlice(*g, c);
    const ExactEval e = EvaluateExact(*g, r.policy, c.max_episode_steps);
    out.info += (reg == Regularizer::kState ? e.i_state_bits : e.i_action_bits) / seeds;
    out.min_reward = std::min(out.min_reward, e.reward);
    out.max_clip = std::max(out.max_clip, r.clip_rate);
  }
  return out;
}

class PaperNav : public ::testing::TestWithParam<Regularizer> {};

TEST_P(PaperNav, InformationOrdersWithBetaAndRewardStaysHigh) {
  const Regularizer reg = GetParam();
  const Summary share = TrainSeeds(reg, 0.025, 5);
  const Summary none = TrainSeeds(reg, 0.0, 5);
  const Summary hide = TrainSeeds(reg, -0.025, 5);
  // Ordering of the mean over 5 seeds, with a margin of 0.05 bit between neighbours
  // (seen here: action 1.00 / 0.66 / 0.46, state 0.45 / 0.33 / 0.22).
  EXPECT_GT(share.info, none.info + 0.05);
  EXPECT_GT(none.info, hide.info + 0.05);
  for (const Summary* s : {&share, &none, &hide}) EXPECT_GE(s->min_reward, 0.9);
  if (reg == Regularizer::kState) {
    // The importance-weight clip (iw_clip = 10) is rarely hit with the paper's settings.
    for (const Summary* s : {&share, &hide}) EXPECT_LT(s->max_clip, 0.02);
  }
}

INSTANTIATE_TEST_SUITE_P(Regularizers, PaperNav, ::testing::Values(Regularizer::kAction, Regularizer::kState),
                         [](const auto& param_info) {
                           return std::string(RegularizerName(param_info.param));
                         });

// The posterior base policy (the optional p(a|s) = sum_g p(g|s) pi_g(a|s)): the
// information against it orders with beta as the paper's does, the reward stays high, and
// the estimate follows it. Measured here over seeds 1-3 (exact, against the posterior
// mixture): +0.025 ~0.67, -0.025 ~0.38 bits; the estimates ~0.73 and ~0.43, above the
// exact values because the state counts remember the early, less goal-bound episodes.
TEST(Alice, PosteriorBasePolicyOrdersWithBetaAndTheEstimateFollowsIt) {
  const GamePtr g = *Game::Builtin("nav5x5");
  auto train = [&](double beta, BasePolicy base, uint64_t seed) {
    AliceConfig c = DefaultAliceConfig();
    c.regularizer = Regularizer::kAction;
    c.beta = beta;
    c.seed = seed;
    c.base_policy = base;
    const AliceResult r = *TrainAlice(*g, c);
    return std::make_pair(r, EvaluateExact(*g, r.policy, c.max_episode_steps));
  };
  double share = 0.0, hide = 0.0;
  for (uint64_t seed = 1; seed <= 3; ++seed) {
    const auto [rs, es] = train(0.025, BasePolicy::kPosterior, seed);
    const auto [rh, eh] = train(-0.025, BasePolicy::kPosterior, seed);
    share += es.i_action_bits_posterior / 3;
    hide += eh.i_action_bits_posterior / 3;
    for (const auto* e : {&es, &eh}) {
      EXPECT_GE(e->reward, 0.9);
      // The posterior mixture is (up to the goals' episode lengths) the one closest to the
      // goals' policies in KL, so the information against it is not above the prior's.
      EXPECT_LE(e->i_action_bits_posterior, e->i_action_bits + 0.01);
    }
    for (const auto& [r, e] : {std::pair{rs, es}, std::pair{rh, eh}}) {
      EXPECT_NEAR(r.i_action_bits_est, e.i_action_bits_posterior, 0.15);
    }
  }
  EXPECT_GT(share, hide + 0.15);
  // It changes training only through the information term: at beta 0 the policy is the
  // paper's, bit for bit; at beta != 0 it is not.
  EXPECT_EQ(train(0.0, BasePolicy::kPosterior, 1).first.policy,
            train(0.0, BasePolicy::kPrior, 1).first.policy);
  EXPECT_NE(train(0.025, BasePolicy::kPosterior, 1).first.policy,
            train(0.025, BasePolicy::kPrior, 1).first.policy);
}

TEST(Alice, BetaZeroIsTheSameForBothRegularizers) {
  const GamePtr g = *Game::Builtin("nav5x5");
  AliceConfig a = DefaultAliceConfig();
  a.regularizer = Regularizer::kAction;
  a.beta = 0.0;
  a.seed = 3;
  a.steps = 20000;
  AliceConfig s = a;
  s.regularizer = Regularizer::kState;
  AliceConfig n = a;
  n.regularizer = Regularizer::kNone;
  const auto ra = *TrainAlice(*g, a);
  EXPECT_EQ(ra.logits, TrainAlice(*g, s)->logits);
  EXPECT_EQ(ra.logits, TrainAlice(*g, n)->logits);
}

TEST(Alice, EntropyAnnealsLogLinearly) {
  EXPECT_DOUBLE_EQ(AnnealedEntropy(0.5, 0.005, 0, 100001), 0.5);
  EXPECT_NEAR(AnnealedEntropy(0.5, 0.005, 50000, 100001), 0.05, 1e-12);
  EXPECT_DOUBLE_EQ(AnnealedEntropy(0.5, 0.005, 100000, 100001), 0.005);
  EXPECT_DOUBLE_EQ(AnnealedEntropy(0.5, 0.005, 200000, 100001), 0.005);
}

TEST(Alice, StopsAfterTheFirstEpisodeThatReachesTheBudget) {
  const GamePtr g = *Game::Builtin("keydoor");
  AliceConfig c = DefaultAliceConfig();
  c.steps = 3000;
  c.seed = 2;
  const AliceResult r = *TrainAlice(*g, c);
  EXPECT_GE(r.steps_taken, c.steps);
  EXPECT_LT(r.steps_taken, c.steps + c.max_episode_steps);
  // Curves are thinned and aligned.
  for (const auto& [name, values] : r.curves) {
    EXPECT_EQ(values.size(), r.curves[0].second.size()) << name;
    EXPECT_LE(values.size(), static_cast<size_t>(kMaxCurvePoints));
  }
}

TEST(Alice, ProgressIsReportedAndCancellationStops) {
  const GamePtr g = *Game::Builtin("nav5x5");
  AliceConfig c = DefaultAliceConfig();
  c.steps = 20000;
  int calls = 0;
  double last = 0.0;
  RunControl control{[&](double f) {
    ++calls;
    EXPECT_GE(f, last);
    last = f;
    return f < 0.5;
  }};
  auto r = TrainAlice(*g, c, &control);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kCancelled);
  EXPECT_GE(last, 0.5);
  EXPECT_LT(last, 0.6);
  EXPECT_GE(calls, 40);
}

// info_in_return: false keeps the information term out of the return (the local
// gradient only), which is what makes a sharing Alice go to her goal instead of lingering.
TEST(Alice, InfoOutsideTheReturnChangesTraining) {
  const GamePtr g = *Game::Builtin("nav5x5");
  AliceConfig c = DefaultAliceConfig();
  c.beta = 0.25;
  c.steps = 20000;
  AliceConfig local = c;
  local.info_in_return = false;
  const AliceResult in_return = *TrainAlice(*g, c);
  const AliceResult local_only = *TrainAlice(*g, local);
  auto mean_value = [](const AliceResult& r) {
    double sum = 0.0;
    for (float v : r.values) sum += v;
    return sum / static_cast<double>(r.values.size());
  };
  // In the return, the bonus of up to 0.25 bit a step is worth up to 0.25 / (1 - 0.8) =
  // 1.25, more than the goal's +1: this Alice lingers while signalling (seen: 53 steps,
  // reward 0.32, values 1.04 on average), the local-gradient one walks to her goal (5
  // steps, reward 1.0, values 0.47). Both signal (1 bit).
  EXPECT_GT(in_return.mean_length, 5 * local_only.mean_length);
  EXPECT_LT(in_return.mean_reward, 0.6);
  EXPECT_GT(local_only.mean_reward, 0.95);
  EXPECT_GT(mean_value(in_return), mean_value(local_only) + 0.3);
  EXPECT_GT(in_return.i_action_bits_est, 0.9);
  EXPECT_GT(local_only.i_action_bits_est, 0.9);
}

}  // namespace
}  // namespace tells
