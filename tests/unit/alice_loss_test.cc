// Alice's per-transition gradient against central finite differences of the loss.
#include "worker/train/alice_loss.h"

#include <gtest/gtest.h>

#include <vector>

#include "worker/train/rng.h"

namespace tells {
namespace {

struct Case {
  const char* name;
  int goals;
  double beta_kl;
  bool counterfactual;
  bool posterior = false;  // pi_0's goal weights drawn afresh each trial, as p(g|s) is
};

class AliceGrad : public ::testing::TestWithParam<Case> {};

TEST_P(AliceGrad, MatchesFiniteDifferences) {
  const Case& c = GetParam();
  Rng rng(5);
  const int n = c.goals * kNumActions;
  std::vector<double> rho(c.goals, 1.0 / c.goals);
  std::vector<double> cf(c.goals);
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<double> logits(n);
    for (double& x : logits) x = 1.5 * rng.Normal();
    const double value = rng.Normal();
    for (double& x : cf) x = rng.Normal();
    if (c.posterior) {
      double sum = 0.0;
      for (double& w : rho) sum += w = 0.05 + rng.Uniform();
      for (double& w : rho) w /= sum;
    }
    TransitionTerms t;
    t.num_goals = c.goals;
    t.rho = rho.data();
    t.goal = static_cast<int>(rng.Below(c.goals));
    t.action = static_cast<int>(rng.Below(kNumActions));
    t.advantage = rng.Normal();
    t.target = rng.Normal();
    t.beta_kl = c.beta_kl;
    t.cf_coef = c.counterfactual ? cf.data() : nullptr;
    t.eta = 0.3;
    t.value_weight = 0.5;
    std::vector<double> grad(n);
    double dv = 0.0;
    AliceTransitionLoss(logits, value, t, grad.data(), &dv);
    const double h = 1e-5;
    for (int i = 0; i < n; ++i) {
      std::vector<double> up = logits, down = logits;
      up[i] += h;
      down[i] -= h;
      const double fd = (AliceTransitionLoss(up, value, t, nullptr, nullptr) -
                         AliceTransitionLoss(down, value, t, nullptr, nullptr)) /
                        (2 * h);
      // Central differences: O(h^2) truncation plus ~1e-11 rounding.
      EXPECT_NEAR(grad[i], fd, 1e-7 + 1e-6 * std::abs(fd)) << c.name << " trial " << trial << " logit " << i;
    }
    const double fdv = (AliceTransitionLoss(logits, value + h, t, nullptr, nullptr) -
                        AliceTransitionLoss(logits, value - h, t, nullptr, nullptr)) /
                       (2 * h);
    EXPECT_NEAR(dv, fdv, 1e-7);
  }
}

INSTANTIATE_TEST_SUITE_P(Losses, AliceGrad,
                         ::testing::Values(Case{"none", 2, 0.0, false}, Case{"action_share", 2, 0.025, false},
                                           Case{"action_hide", 2, -0.25, false},
                                           Case{"action_3goals", 3, 0.7, false},
                                           Case{"action_posterior", 3, 0.7, false, true},
                                           Case{"state", 2, 0.0, true}, Case{"state_4goals", 4, 0.0, true}),
                         [](const auto& param_info) { return std::string(param_info.param.name); });

TEST(AliceGrad, KlGradientReachesEveryGoal) {
  // With the KL term alone, the gradient flows into the other goals' logits through pi_0.
  std::vector<double> rho = {0.5, 0.5};
  std::vector<double> logits = {0.3, -0.2, 0.9, 0.0, 0.1, -0.5, 0.4, 0.2, -0.1, 0.6};
  TransitionTerms t;
  t.num_goals = 2;
  t.rho = rho.data();
  t.goal = 0;
  t.beta_kl = 1.0;
  t.value_weight = 0.0;
  std::vector<double> grad(10);
  AliceTransitionLoss(logits, 0.0, t, grad.data(), nullptr);
  double other = 0.0;
  for (int i = 5; i < 10; ++i) other += std::abs(grad[i]);
  EXPECT_GT(other, 1e-3);
}

TEST(Softmax, StableForLargeLogits) {
  const double logits[5] = {1000.0, 999.0, -1000.0, 0.0, 1000.0};
  double p[5], logp[5];
  Softmax(logits, 5, p, logp);
  double sum = 0.0;
  for (double x : p) sum += x;
  EXPECT_NEAR(sum, 1.0, 1e-12);
  EXPECT_NEAR(p[0], p[4], 1e-15);
  EXPECT_TRUE(std::isfinite(logp[2]));
}

}  // namespace
}  // namespace tells
