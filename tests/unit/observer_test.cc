// The ideal observer and the reference Bobs against brute force and hand-made Alices.
#include "worker/train/observer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <vector>

#include "common/game/distributions.h"
#include "common/job/job.h"
#include "server/sweep.h"
#include "worker/job/configs.h"
#include "worker/train/alice.h"
#include "worker/train/rng.h"

namespace tells {
namespace {

constexpr int A = kNumActions;

// A tiny map: two goals and seven cells Alice may spawn on.
GamePtr TinyGame() {
  return *Game::FromMap("name: tiny\nmax_steps: 6\nmap:\nG0 . G1\n. . .\n. . .\n", "tiny");
}

std::vector<double> RandomPolicy(const Game& g, uint64_t seed, double scale) {
  Rng rng(seed);
  std::vector<double> pi(static_cast<size_t>(g.num_goals()) * g.num_states() * A);
  for (size_t i = 0; i < pi.size(); i += A) {
    double logits[A], logp[A];
    for (double& x : logits) x = scale * rng.Normal();
    Softmax(logits, A, &pi[i], logp);
  }
  return pi;
}

struct Exact {
  std::vector<double> bits, p_true;  // [t], t = 0 .. cap
  double steps_to_90 = 0.0;
};

double Entropy(const std::vector<double>& w) {
  double total = 0.0, h = 0.0;
  for (double x : w) total += x;
  for (double x : w) {
    if (x > 0.0) h -= x / total * std::log2(x / total);
  }
  return h;
}

// Every prefix of every episode, weighted by its probability under each goal.
class BruteForce {
 public:
  BruteForce(const Game& g, const std::vector<double>& pi, int cap)
      : g_(g), pi_(pi), cap_(cap), h_(cap + 1, 0.0), p_true_(cap + 1, 0.0) {}
  Exact Run() {
    const auto spawns = g_.spawn_states(Role::kAlice);
    const double start = 1.0 / g_.num_goals() / static_cast<double>(spawns.size());
    for (int s : spawns) Visit(s, 0, std::vector<double>(g_.num_goals(), start), -1);
    Exact e;
    for (int t = 0; t <= cap_; ++t) {
      e.bits.push_back(1.0 - h_[t]);
      e.p_true.push_back(p_true_[t]);
    }
    e.steps_to_90 = steps_;
    return e;
  }

 private:
  // w[g] = rho_g P(prefix | g) for the prefix ending in state s after t steps; first[g]
  // the first step at which p(g | prefix) >= 0.9 on this path, or -1.
  void Visit(int s, int t, const std::vector<double> w, int ended_at, std::vector<int> first = {}) {
    const int K = g_.num_goals();
    if (first.empty()) first.assign(K, -1);
    double total = 0.0;
    for (double x : w) total += x;
    for (int g = 0; g < K; ++g) {
      if (first[g] < 0 && w[g] / total >= 0.9) first[g] = t;
    }
    const bool over = t == cap_ || g_.is_terminal(s);
    // An ended episode keeps its last posterior for every later step.
    for (int u = t; u <= (over ? cap_ : t); ++u) {
      h_[u] += total * Entropy(w);
      for (int g = 0; g < K; ++g) p_true_[u] += w[g] * (w[g] / total);
    }
    if (over) {
      for (int g = 0; g < K; ++g) steps_ += w[g] * (first[g] >= 0 ? first[g] : t);
      return;
    }
    for (int a = 0; a < A; ++a) {
      std::vector<double> next(K);
      for (int g = 0; g < K; ++g) next[g] = w[g] * pi_[(g * g_.num_states() + s) * A + a];
      Visit(g_.Step(Role::kAlice, s, a).next, t + 1, next, ended_at, first);
    }
  }

  const Game& g_;
  const std::vector<double>& pi_;
  int cap_;
  std::vector<double> h_, p_true_;
  double steps_ = 0.0;
};

ObserverConfig Config(int cap, int episodes = 10000) {
  return {.seed = 7, .episodes = episodes, .max_episode_steps = cap, .gamma = 0.99};
}

TEST(Observer, PosteriorCurvesAgreeWithEveryPrefixEnumerated) {
  const GamePtr g = TinyGame();
  const std::vector<double> pi = RandomPolicy(*g, 5, 1.5);
  const Exact exact = BruteForce(*g, pi, 6).Run();
  const ObserverResult mc = EvaluateObserver(*g, pi, Config(6));
  ASSERT_GE(mc.bits.size(), 2u);
  EXPECT_EQ(mc.bits[0], 0.0);
  EXPECT_EQ(mc.p_true[0], 0.5);
  // Monte Carlo over 10,000 seeded episodes: within 4 standard errors (and 1e-9 where the
  // error is 0, as at t = 0).
  for (size_t t = 0; t < mc.bits.size(); ++t) {
    EXPECT_NEAR(mc.bits[t], exact.bits[t], 4 * mc.bits_se[t] + 1e-9) << "t = " << t;
    EXPECT_NEAR(mc.p_true[t], exact.p_true[t], 4 * mc.p_true_se[t] + 1e-9) << "t = " << t;
  }
  EXPECT_GT(exact.bits.back(), 0.05);  // the policy does tell, so the comparison means something
  EXPECT_NEAR(mc.steps_to_90, exact.steps_to_90, 4 * mc.steps_to_90_se);
}

TEST(Observer, OnePrefixPosteriorIsBayesRule) {
  const GamePtr g = TinyGame();
  const std::vector<double> pi = RandomPolicy(*g, 9, 2.0);
  const int S = g->num_states();
  GoalPosterior post(2);
  double w0 = 0.5, w1 = 0.5;
  int s = g->spawn_states(Role::kAlice)[3];
  for (int a : {kUp, kLeft, kStay, kRight}) {
    post.Observe(pi, S, s, a);
    w0 *= pi[(0 * S + s) * A + a];
    w1 *= pi[(1 * S + s) * A + a];
    s = g->Step(Role::kAlice, s, a).next;
    EXPECT_NEAR(post.p()[0], w0 / (w0 + w1), 1e-15);
  }
}

TEST(Observer, AGoalBlindAliceTellsNothing) {
  const GamePtr g = *Game::Builtin("nav5x5");
  std::vector<double> pi = RandomPolicy(*g, 3, 1.0);
  const size_t half = pi.size() / 2;
  std::copy(pi.begin(), pi.begin() + half, pi.begin() + half);  // goal 1 acts as goal 0
  const ObserverResult r = EvaluateObserver(*g, pi, Config(100, 2000));
  for (size_t t = 0; t < r.bits.size(); ++t) {
    EXPECT_EQ(r.bits[t], 0.0) << t;
    EXPECT_EQ(r.p_true[t], 0.5) << t;
  }
  EXPECT_EQ(r.never_90, 1.0);
}

// Goal 0 always LEFT, goal 1 always RIGHT: her first move names the goal.
std::vector<double> RevealingPolicy(const Game& g) {
  const int S = g.num_states();
  std::vector<double> pi(2 * static_cast<size_t>(S) * A, 0.0);
  for (int s = 0; s < S; ++s) {
    pi[(0 * S + s) * A + kLeft] = 1.0;
    pi[(1 * S + s) * A + kRight] = 1.0;
  }
  return pi;
}

TEST(Observer, ARevealingAliceTellsOneBitAtHerFirstMove) {
  const GamePtr g = *Game::Builtin("nav5x5");
  const ObserverResult r = EvaluateObserver(*g, RevealingPolicy(*g), Config(100, 2000));
  ASSERT_GE(r.bits.size(), 2u);
  EXPECT_EQ(r.bits[0], 0.0);
  for (size_t t = 1; t < r.bits.size(); ++t) {
    EXPECT_EQ(r.bits[t], 1.0) << t;
    EXPECT_EQ(r.p_true[t], 1.0) << t;
  }
  EXPECT_EQ(r.steps_to_90, 1.0);
  EXPECT_EQ(r.never_90, 0.0);
}

TEST(Observer, TheBayesBobIsTheOracleAgainstARevealingAlice) {
  const GamePtr g = *Game::Builtin("nav5x5");
  const ObserverResult r = EvaluateObserver(*g, RevealingPolicy(*g), Config(100, 2000));
  EXPECT_EQ(r.bayes.normalized_length, r.oracle.normalized_length);
  EXPECT_EQ(r.bayes.bob_length, r.oracle.bob_length);
  EXPECT_EQ(r.bayes.bob_beats_or_ties, r.oracle.bob_beats_or_ties);
  EXPECT_EQ(r.oracle.bob_reward, 1.0);  // he always walks to the goal he is told
}

TEST(Observer, OracleBobWalksShortestPaths) {
  // On nav5x5 from a uniform spawn, the mean distance to a top corner is known.
  const GamePtr g = *Game::Builtin("nav5x5");
  const std::vector<double> q = BobActionValues(*g, 0.99);
  // Bottom-left cell (0,4): 4 steps to G0, so V = 0.99^3 and UP is the best move.
  const int s = 4 * 5 + 0;
  EXPECT_NEAR(q[(0 * 25 + s) * A + kUp], std::pow(0.99, 3), 1e-12);
  EXPECT_LT(q[(0 * 25 + s) * A + kStay], q[(0 * 25 + s) * A + kUp]);
  EXPECT_NEAR(q[(0 * 25 + s) * A + kLeft], -0.1 + std::pow(0.99, 4), 1e-12);  // a bump
}

TEST(Observer, KeydoorValuesGoThroughBobsKey) {
  const GamePtr g = *Game::Builtin("keydoor");
  const std::vector<double> q = BobActionValues(*g, 0.99);
  // Bob's spawn (1,2), no key: b0 is two steps up, then D0 one step left: 3 steps.
  const int s = g->spawn_states(Role::kBob)[0];
  double best = -1e9;
  for (int a = 0; a < A; ++a) best = std::max(best, q[(0 * g->num_states() + s) * A + a]);
  EXPECT_NEAR(best, std::pow(0.99, 2), 1e-12);
}

TEST(Observer, SameBytesEveryRun) {
  const GamePtr g = *Game::Builtin("keydoor");
  const std::vector<double> pi = RandomPolicy(*g, 11, 1.0);
  const ObserverResult a = EvaluateObserver(*g, pi, Config(100, 3000));
  const ObserverResult b = EvaluateObserver(*g, pi, Config(100, 3000));
  EXPECT_EQ(a.bits, b.bits);
  EXPECT_EQ(a.p_true_se, b.p_true_se);
  EXPECT_EQ(a.bayes.normalized_length, b.bayes.normalized_length);
}

// Every Alice of the quick sweep, trained as a worker would: the Bayes Bob never does
// better than the oracle, who is told what the Bayes Bob must infer.
TEST(Observer, TheBayesBobIsNeverBetterThanTheOracleOnTheQuickSweep) {
  std::ifstream in(TELLS_SOURCE_DIR "/deploy/sweeps/quick.yaml");
  std::stringstream text;
  text << in.rdbuf();
  int alices = 0;
  for (const std::string& doc : SweepDocuments(text.str())) {
    auto plan = ExpandSweep(doc, "quick.yaml", {}, SweepLimits());
    ASSERT_TRUE(plan.ok()) << plan.status();
    for (const PlannedAlice& planned : plan->alices) {
      auto job = ParseJobText(planned.config_json, "alice", ".");
      ASSERT_TRUE(job.ok()) << job.status();
      auto alice = TrainAlice(*job->game, AliceConfigOf(*job));
      ASSERT_TRUE(alice.ok());
      const ObserverResult r = EvaluateObserver(*job->game, alice->policy, Config(100, 2000));
      EXPECT_LE(r.oracle.bob_length, r.bayes.bob_length) << planned.config_json;
      EXPECT_GE(r.oracle.bob_reward, r.bayes.bob_reward) << planned.config_json;
      EXPECT_LE(r.oracle.normalized_length, r.bayes.normalized_length) << planned.config_json;
      EXPECT_GE(r.oracle.bob_beats_or_ties, r.bayes.bob_beats_or_ties) << planned.config_json;
      ++alices;
    }
  }
  EXPECT_EQ(alices, 24);
}

}  // namespace
}  // namespace tells
