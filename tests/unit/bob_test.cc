// Bob trained against frozen Alices: the information an Alice shares is worth steps to Bob.
#include "worker/train/bob.h"
#include "worker/job/configs.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "worker/train/alice.h"

// Counts heap allocations, to check that training's inner loops allocate nothing.
namespace {
std::atomic<int64_t> g_allocations{0};
}
void* operator new(size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, size_t) noexcept { std::free(p); }

namespace tells {
namespace {

std::vector<double> TrainedAlice(double beta, uint64_t seed) {
  const GamePtr g = *Game::Builtin("nav5x5");
  AliceConfig c = DefaultAliceConfig();
  c.beta = beta;
  c.seed = seed;
  return TrainAlice(*g, c)->policy;
}

TEST(Bob, HidingAliceMakesBobSlower) {
  const GamePtr g = *Game::Builtin("nav5x5");
  double share = 0.0, hide = 0.0, share_wins = 0.0, hide_wins = 0.0;
  for (uint64_t seed = 1; seed <= 2; ++seed) {
    BobConfig c = DefaultBobConfig();  // the defaults: 200k steps, lr 5e-5, eta 0.5 -> 0.01
    c.seed = seed;
    c.eval_episodes = 4000;
    const BobResult s = *TrainBob(*g, TrainedAlice(0.025, seed), c);
    const BobResult h = *TrainBob(*g, TrainedAlice(-0.025, seed), c);
    share += s.eval.normalized_length / 2;
    hide += h.eval.normalized_length / 2;
    share_wins += s.eval.alice_beats_bob / 2;
    hide_wins += h.eval.alice_beats_bob / 2;
    for (const BobResult* r : {&s, &h}) {
      EXPECT_LE(r->eval.bob_beats_or_ties + r->eval.alice_beats_bob, 1.0 + 1e-12);
      EXPECT_GT(r->eval.bob_reward, 0.5) << "Bob learns to reach the goal";
    }
  }
  // Seen here: 1.04 vs 1.26 (the paper: about 30% slower); alice_beats_bob 0.45 vs 0.57.
  EXPECT_GT(hide, share * 1.1);
  EXPECT_GT(hide_wins, share_wins + 0.05);
}

TEST(Bob, CurvesUseThePapersWindowsAndAreThinned) {
  const GamePtr g = *Game::Builtin("nav5x5");
  BobConfig c = DefaultBobConfig();
  c.steps = 30000;
  c.eval_episodes = 100;
  const BobResult r = *TrainBob(*g, TrainedAlice(0.025, 1), c);
  std::vector<std::string> names;
  for (const auto& [name, values] : r.curves) {
    names.push_back(name);
    EXPECT_LE(values.size(), static_cast<size_t>(kMaxCurvePoints));
    EXPECT_EQ(values.size(), r.curves[0].second.size());
  }
  EXPECT_EQ(names, (std::vector<std::string>{"step", "normalized_length", "bob_length", "alice_length",
                                             "bob_reward", "bob_beats_or_ties", "alice_beats_bob"}));
  EXPECT_EQ(r.curves[0].second.back(), static_cast<double>(r.steps_taken));
}

TEST(Bob, InnerLoopsAllocateNothing) {
  const GamePtr g = *Game::Builtin("nav5x5");
  const auto alice = TrainedAlice(0.025, 1);
  auto count = [&](int64_t steps) {
    BobConfig c = DefaultBobConfig();
    c.steps = steps;
    c.eval_episodes = 10;
    const int64_t before = g_allocations.load();
    const BobResult r = *TrainBob(*g, alice, c);
    return std::make_pair(g_allocations.load() - before, r.episodes);
  };
  // The counter sees what allocates: a loop of 1,000 allocations counts 1,000 or more.
  const int64_t before = g_allocations.load();
  for (int i = 0; i < 1000; ++i) delete new std::vector<int>(8);
  ASSERT_GE(g_allocations.load() - before, 1000);
  const auto [small, small_episodes] = count(10000);
  const auto [large, large_episodes] = count(40000);
  EXPECT_GT(small, 0);  // setting a training up allocates its buffers
  // Only the per-episode curve vectors grow (amortised doubling): a few dozen allocations
  // for 30k more steps, against one or more per transition if the loop allocated.
  EXPECT_LT(large - small, 200) << small_episodes << " vs " << large_episodes << " episodes";
}

}  // namespace
}  // namespace tells
