// Mutation tests of everything that reads untrusted input: results, sweep files, job
// documents and map files. Each starts from valid inputs, damages them in many seeded ways, and
// checks what must hold for every input, valid or not: no crash and no escaping
// exception, an error that names its source, and for what is accepted, that every later
// reader accepts it too (the coordinator must not store what a worker or a client then
// refuses).
//
// The seeds and the number of rounds are fixed, so a failure names the round that shows
// it and repeats. TELLS_MUTATION_ROUNDS raises the rounds for a longer search (for
// example under a sanitizer build: see the README's "Testing").
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <map>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "common/game/game.h"
#include "common/job/result.h"
#include "nlohmann/json.hpp"
#include "server/checked_result.h"
#include "server/sweep.h"
#include "tests/mutator.h"
#include "worker/job/run.h"

namespace tells {
namespace {

using json = nlohmann::json;
using testing::MutationRounds;
using testing::Mutator;

// A real Alice result, small enough to damage many times.
const v1::Result& AliceResult() {
  static const v1::Result result = [] {
    const json j = {{"role", "alice"}, {"game", "nav5x5"}, {"regularizer", "action"},
                    {"beta", 0.025},   {"seed", 3},        {"steps", 300}};
    auto spec = ParseJob(j, "test", ".");
    EXPECT_TRUE(spec.ok()) << spec.status();
    auto r = spec.ok() ? RunJob(*spec) : absl::StatusOr<v1::Result>(spec.status());
    EXPECT_TRUE(r.ok()) << r.status();
    return r.ok() ? *r : v1::Result();
  }();
  return result;
}

TEST(Mutation, AResultIsEitherRefusedOrStoredAsItSays) {
  const v1::Result& original = AliceResult();
  v1::Result unsigned_result = original;
  unsigned_result.clear_digest();
  const std::string signed_bytes = original.SerializeAsString();
  const std::string body = unsigned_result.SerializeAsString();
  Mutator m(2);
  int parsed = 0, checked = 0;
  const int rounds = MutationRounds(3000);
  for (int i = 0; i < rounds; ++i) {
    // Half the rounds damage the signed bytes (the digest catches what still parses),
    // half damage the body and sign it again as a worker would (the checks of the
    // fields must catch it).
    v1::Result r;
    if (!r.ParseFromString(m.Mutate(i % 2 == 0 ? signed_bytes : body))) continue;
    ++parsed;
    if (i % 2 == 1) SignResult(&r);
    auto c = CheckCompletedResult(r, original.key());
    if (!c.ok()) {
      const auto code = c.status().code();
      ASSERT_TRUE(code == absl::StatusCode::kInvalidArgument || code == absl::StatusCode::kDataLoss)
          << "round " << i << ": " << c.status();
      continue;
    }
    ++checked;
    // What the coordinator stores reads back as the result said.
    v1::Curves curves;
    ASSERT_TRUE(curves.ParseFromString(c->curves)) << "round " << i;
    ASSERT_EQ(curves.curves_size(), r.curves_size()) << "round " << i;
    for (int k = 0; k < r.curves_size(); ++k)
      EXPECT_EQ(curves.curves(k).name(), r.curves(k).name()) << "round " << i;
    if (r.has_policy()) {
      v1::Policy policy;
      ASSERT_TRUE(policy.ParseFromString(c->policy)) << "round " << i;
      EXPECT_EQ(policy.digest(), c->policy_digest) << "round " << i;
      EXPECT_TRUE(CheckPolicyShape(PolicyOf(policy).pi, **Game::Builtin("nav5x5")).ok() ||
                  policy.width() != 5 || policy.height() != 5)
          << "round " << i;
    }
    for (const auto& [name, value] : c->metrics)
      EXPECT_TRUE(std::isfinite(value)) << "round " << i << ": " << name;
  }
  // Both outcomes are reached often enough for the checks to mean something.
  EXPECT_GT(parsed, rounds / 10);
  EXPECT_GT(checked, 0);  // some damage leaves a valid result (a value changed and signed)
  EXPECT_LT(checked, parsed);
}

TEST(Mutation, ASweepIsRefusedByNameOrExpandsIntoJobsAWorkerRuns) {
  const std::vector<std::string> seeds = {
      "name: s\ngame: nav5x5\nalice:\n  regularizer: [action, state]\n  beta: [0.025, 0.0, -0.025]\n"
      "  seeds: 2\n  steps: 1000\nbob:\n  per_alice: 2\n  steps: 500\n",
      "name: k\ngame: keydoor\npriority: 3\nalice:\n  regularizer: state\n  beta: -0.01\n"
      "  seeds: [11, 12]\n  steps: 2000\n  base_policy: [prior, posterior]\n",
      "name: m\ngame: room.txt\nalice:\n  regularizer: action\n  beta: 0.1\n  seeds: 1\n  steps: 100\n"
      "bob:\n  per_alice: 1\n  steps: [100, 200]\n",
  };
  const std::map<std::string, std::string> files = {{"room.txt", std::string(Game::BuiltinMap("nav5x5"))}};
  SweepLimits limits;
  limits.max_jobs = 500;
  Mutator m(3);
  int expanded = 0;
  const int rounds = MutationRounds(1500);
  for (int i = 0; i < rounds; ++i) {
    const std::string yaml = m.Mutate(seeds[i % seeds.size()]);
    absl::StatusOr<SweepPlan> plan;
    try {
      plan = ExpandSweep(yaml, "fuzz.yaml", files, limits);
    } catch (const std::exception& e) {
      FAIL() << "round " << i << ": threw " << e.what() << " on\n" << yaml;
    }
    if (!plan.ok()) {
      ASSERT_EQ(plan.status().code(), absl::StatusCode::kInvalidArgument) << "round " << i;
      ASSERT_EQ(plan.status().message().rfind("fuzz.yaml", 0), 0u)
          << "round " << i << ": the error does not name the file: " << plan.status();
      continue;
    }
    ++expanded;
    ASSERT_LE(plan->size(), limits.max_jobs) << "round " << i;
    // Every Alice the sweep gives is a job a worker parses, with the key the coordinator
    // stored for it.
    for (const auto& a : plan->alices) {
      auto spec = ParseJobText(a.config_json, "job", ".");
      ASSERT_TRUE(spec.ok()) << "round " << i << ": " << spec.status() << "\n" << yaml;
      EXPECT_EQ(spec->key, a.key) << "round " << i;
    }
    for (const auto& b : plan->bobs) {
      ASSERT_LT(b.alice, plan->alices.size()) << "round " << i;
      ASSERT_TRUE(json::accept(b.config_json)) << "round " << i;
    }
  }
  EXPECT_GT(expanded, 0);
}

TEST(Mutation, AJobIsRefusedByNameOrParsesToItsOwnNormalForm) {
  const json policy = json::parse(ResultJson(AliceResult()).dump())["policy"];
  const std::vector<std::string> seeds = {
      R"({"role":"alice","game":"nav5x5","regularizer":"action","beta":0.025,"seed":1,"steps":100})",
      R"({"role":"alice","game":"keydoor","regularizer":"state","beta":-0.5,"seed":7,"steps":50,"base_policy":"posterior"})",
      json({{"role", "bob"}, {"game", "nav5x5"}, {"seed", 2}, {"steps", 100}, {"alice_policy", policy}})
          .dump(),
  };
  Mutator m(4);
  int parsed = 0;
  const int rounds = MutationRounds(3000);
  for (int i = 0; i < rounds; ++i) {
    const std::string text = m.Mutate(seeds[i % seeds.size()]);
    absl::StatusOr<JobSpec> spec;
    try {
      spec = ParseJobText(text, "job.json", ".");
    } catch (const std::exception& e) {
      FAIL() << "round " << i << ": threw " << e.what() << " on " << json(text).dump();
    }
    if (!spec.ok()) {
      ASSERT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument) << "round " << i;
      ASSERT_EQ(spec.status().message().rfind("job.json", 0), 0u) << "round " << i << ": " << spec.status();
      continue;
    }
    ++parsed;
    if (spec->role == Role::kBob) {
      // A Bob's normal form names his Alice's policy by digest: the policy must be whole.
      const Game& g = *spec->game;
      EXPECT_EQ(spec->alice_policy.pi.size(),
                static_cast<size_t>(g.num_goals()) * g.num_states() * kNumActions)
          << "round " << i;
      EXPECT_EQ(spec->normalized.value("alice_policy_digest", ""), spec->alice_policy.digest)
          << "round " << i;
      continue;
    }
    // An Alice's normal form is a fixed point: parsed again it gives the same job and key.
    auto again = ParseJobText(spec->normalized.dump(), "normalized", ".");
    ASSERT_TRUE(again.ok()) << "round " << i << ": " << again.status();
    EXPECT_EQ(again->key, spec->key) << "round " << i;
    EXPECT_EQ(again->normalized, spec->normalized) << "round " << i;
  }
  EXPECT_GT(parsed, 0);
}

TEST(Mutation, AMapIsRefusedByLineOrGivesAPlayableGame) {
  const std::vector<std::string> seeds = {std::string(Game::BuiltinMap("nav5x5")),
                                          std::string(Game::BuiltinMap("keydoor"))};
  Mutator m(5);
  int parsed = 0;
  const int rounds = MutationRounds(3000);
  for (int i = 0; i < rounds; ++i) {
    const std::string text = m.Mutate(seeds[i % seeds.size()]);
    absl::StatusOr<GamePtr> game;
    try {
      game = Game::FromMap(text, "map.txt");
    } catch (const std::exception& e) {
      FAIL() << "round " << i << ": threw " << e.what() << " on " << json(text).dump();
    }
    if (!game.ok()) {
      ASSERT_EQ(game.status().message().rfind("map.txt", 0), 0u) << "round " << i << ": " << game.status();
      continue;
    }
    ++parsed;
    const Game& g = **game;
    ASSERT_GT(g.num_goals(), 0) << "round " << i;
    ASSERT_GT(g.num_states(), 0) << "round " << i;
    // Its own map text reads back as the same game.
    auto again = Game::FromMap(g.map_text(), "again");
    ASSERT_TRUE(again.ok()) << "round " << i << ": " << again.status();
    EXPECT_EQ((*again)->map_text(), g.map_text()) << "round " << i;
  }
  EXPECT_GT(parsed, 0);
}

// Nesting far deeper than any real input: each reader refuses it without recursing a
// level per bracket (which would overflow the stack of the thread that reads it).
TEST(Mutation, DeepNestingIsRefusedWithoutExhaustingTheStack) {
  constexpr size_t kDepth = 1000000;
  const std::string deep = std::string(kDepth, '[') + std::string(kDepth, ']');
  EXPECT_FALSE(ParseJobText(R"({"role":"alice","x":)" + deep + "}", "job.json", ".").ok());
  EXPECT_FALSE(ExpandSweep("name: " + deep, "s.yaml", {}, SweepLimits{}).ok());
  EXPECT_FALSE(
      ExpandSweep("name: s\nalice: {steps: " + std::string(100000, '{'), "s.yaml", {}, SweepLimits{}).ok());
}

}  // namespace
}  // namespace tells
