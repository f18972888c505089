// Sweep files: expansion into jobs, and every problem reported as file:line:col: field: reason.
#include "server/sweep.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <set>
#include <string>

#include "common/base/files.h"
#include "common/base/strings.h"
#include "common/base/utf8.h"
#include "nlohmann/json.hpp"
#include "worker/job/run.h"

namespace tells {
namespace {

absl::StatusOr<SweepPlan> Expand(const std::string& yaml, size_t max_jobs = 100000) {
  SweepLimits limits;
  limits.max_jobs = max_jobs;
  return ExpandSweep(yaml, "s.yaml", {}, limits);
}

std::string Error(const std::string& yaml, size_t max_jobs = 100000) {
  auto plan = Expand(yaml, max_jobs);
  EXPECT_FALSE(plan.ok()) << yaml;
  if (plan.ok()) return "";
  EXPECT_EQ(plan.status().code(), absl::StatusCode::kInvalidArgument);
  return std::string(plan.status().message());
}

TEST(Sweep, ExpandsTheGridSeedsAndBobs) {
  auto plan = Expand(R"(name: paper-nav
game: nav5x5
alice:
  regularizer: [action, state]
  beta: [0.025, 0.0, -0.025]
  seeds: 5
  steps: 1000
bob:
  per_alice: 10
  steps: 2000
)");
  ASSERT_TRUE(plan.ok()) << plan.status();
  EXPECT_EQ(plan->name, "paper-nav");
  EXPECT_EQ(plan->alices.size(), 30u);
  EXPECT_EQ(plan->bobs.size(), 300u);
  const auto first = nlohmann::json::parse(plan->alices[0].config_json);
  EXPECT_EQ(first["regularizer"], "action");
  EXPECT_EQ(first["beta"], 0.025);
  EXPECT_EQ(first["seed"], 1);
  EXPECT_EQ(first["steps"], 1000);
  const auto bob = nlohmann::json::parse(plan->bobs[9].config_json);
  EXPECT_EQ(bob["role"], "bob");
  EXPECT_EQ(bob["seed"], 10);
  EXPECT_EQ(bob["steps"], 2000);
  EXPECT_EQ(plan->bobs[10].alice, 1u);
  // Keys are distinct per Alice.
  EXPECT_NE(plan->alices[0].key, plan->alices[1].key);
}

// Every Alice's document and key are those of her job parsed alone, and no two are equal.
void ExpectEachAliceIsWhatParsingItAloneGives(const SweepPlan& plan) {
  std::set<std::string> keys;
  for (const auto& a : plan.alices) {
    auto spec = ParseJob(nlohmann::json::parse(a.config_json), "test", ".");
    ASSERT_TRUE(spec.ok()) << spec.status();
    EXPECT_EQ(spec->key, a.key) << a.config_json;
    EXPECT_EQ(nlohmann::json(spec->normalized).dump(), a.config_json);
    keys.insert(a.key);
  }
  EXPECT_EQ(keys.size(), plan.alices.size());
}

// Jobs that differ only in their seed are parsed once and re-keyed: each must be exactly
// what parsing it alone gives.
TEST(Sweep, ObserversAreAskedForLikeBobs) {
  const std::string base = "name: x\ngame: nav5x5\nalice:\n  beta: [0.1, -0.1]\n  seeds: 3\n";
  EXPECT_TRUE(Expand(base)->observers.empty());
  EXPECT_TRUE(Expand(base + "observer: false\n")->observers.empty());
  auto one = Expand(base + "observer: true\n");
  ASSERT_TRUE(one.ok()) << one.status();
  ASSERT_EQ(one->observers.size(), 6u);
  EXPECT_EQ(one->size(), 12u);
  const auto job = nlohmann::json::parse(one->observers[5].config_json);
  EXPECT_EQ(job["role"], "observer");
  EXPECT_EQ(job["seed"], 1);
  EXPECT_EQ(one->observers[5].alice, 5u);
  auto grid = Expand(base + "observer:\n  per_alice: 2\n  eval_episodes: [1000, 2000]\n");
  ASSERT_TRUE(grid.ok()) << grid.status();
  EXPECT_EQ(grid->observers.size(), 24u);
  EXPECT_EQ(Error(base + "observer:\n  steps: 5\n").find("s.yaml:7:3: observer.steps: unknown field"), 0u);
  EXPECT_NE(Error(base + "observer: [1]\n").find("observer: expected a mapping"), std::string::npos);
  // Counted against the limit like every job.
  EXPECT_NE(Error(base + "observer:\n  per_alice: 5\n", 30).find("expands to 36 jobs"), std::string::npos);
}

TEST(Sweep, EverySeedsJobIsWhatParsingItAloneGives) {
  auto plan = Expand(R"(name: seeds
game: keydoor
alice:
  regularizer: [action, state]
  beta: [0.5, -0.25]
  seeds: [7, 0, 9007199254740992, 3]
  steps: 1000
  lr: 0.01
)");
  ASSERT_TRUE(plan.ok()) << plan.status();
  ASSERT_EQ(plan->alices.size(), 16u);
  ExpectEachAliceIsWhatParsingItAloneGives(*plan);
  EXPECT_EQ(nlohmann::json::parse(plan->alices[2].config_json)["seed"], 9007199254740992);
}

// The base policy is a grid axis like any other; the paper's (prior) is the job without it.
TEST(Sweep, TheBasePolicyIsAnAxis) {
  auto plan = Expand("name: x\ngame: nav5x5\nalice:\n  beta: 0.025\n  base_policy: [prior, posterior]\n");
  ASSERT_TRUE(plan.ok()) << plan.status();
  ASSERT_EQ(plan->alices.size(), 2u);
  ExpectEachAliceIsWhatParsingItAloneGives(*plan);
  EXPECT_FALSE(nlohmann::json::parse(plan->alices[0].config_json).contains("base_policy"));
  EXPECT_EQ(nlohmann::json::parse(plan->alices[1].config_json)["base_policy"], "posterior");
  auto plain = Expand("name: x\ngame: nav5x5\nalice:\n  beta: 0.025\n");
  ASSERT_TRUE(plain.ok()) << plain.status();
  EXPECT_EQ(plain->alices[0].key, plan->alices[0].key);
}

// Every sweep file the repository ships (deploy/sweeps) expands, each YAML document as
// the coordinator splits it (SweepDocuments): a change to the sweep format cannot leave
// them behind.
TEST(Sweep, TheShippedSweepFilesExpand) {
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(TELLS_SOURCE_DIR "/deploy/sweeps")) {
    if (e.path().extension() != ".yaml") continue;
    ++files;
    const auto text = ReadFile(e.path());
    ASSERT_TRUE(text.ok()) << e.path();
    for (const auto& d : SweepDocuments(*text)) {
      auto plan = Expand(d);
      ASSERT_TRUE(plan.ok()) << e.path() << ": " << plan.status();
      EXPECT_FALSE(plan->alices.empty()) << e.path();
    }
  }
  EXPECT_GE(files, 5);  // quick, paper, paper-nav, paper-keydoor, posterior
}

// A name is shown in terminals and logs: only a safe set of characters, said in the error.
TEST(Sweep, NamesAreASafeSetOfCharacters) {
  EXPECT_TRUE(Expand("name: paper-nav_2.b\ngame: nav5x5\nalice:\n  steps: 100\n").ok());
  const std::string rule = "a name is letters, digits, '.', '_' and '-' only, 1 to 128 of them";
  for (const std::string& name : std::vector<std::string>{"\"two words\"", "\"a\\e[31mred\"", "\"nul\\0\"",
                                                          "caf\xc3\xa9", std::string(129, 'x')}) {
    const std::string error = Error("name: " + name + "\ngame: nav5x5\nalice:\n  steps: 100\n");
    EXPECT_NE(error.find("s.yaml:1:7: name: '"), std::string::npos) << error;
    EXPECT_NE(error.find(rule), std::string::npos) << error;
    for (char c : error) EXPECT_GE(static_cast<unsigned char>(c), 0x20) << error;  // shown escaped
  }
}

TEST(Sweep, ExplicitSeedsAndNoBobs) {
  auto plan = Expand("name: x\ngame: keydoor\nalice:\n  beta: -0.25\n  seeds: [11, 12, 13]\n");
  ASSERT_TRUE(plan.ok()) << plan.status();
  EXPECT_EQ(plan->alices.size(), 3u);
  EXPECT_TRUE(plan->bobs.empty());
  EXPECT_EQ(nlohmann::json::parse(plan->alices[2].config_json)["seed"], 13);
}

TEST(Sweep, ErrorsNameFileLineColumnAndField) {
  EXPECT_EQ(Error("name: x\ngame: nav5x5\ncolour: red\nalice:\n  beta: 0\n"),
            "s.yaml:3:1: colour: unknown field (known: name, game, priority, alice, bob, observer)");
  EXPECT_EQ(Error("name: x\ngame: nav5x5\nalice:\n  betta: 0\n").substr(0, 41),
            "s.yaml:4:3: alice.betta: unknown field (k");
  EXPECT_EQ(Error("name: x\ngame: nav5x5\nalice:\n  beta: high\n"),
            "s.yaml:4:9: alice.beta: expected a number, got string");
  EXPECT_EQ(Error("name: x\ngame: nav5x5\nalice:\n  beta: .nan\n"),
            "s.yaml:4:9: alice.beta: must be a finite number");
  EXPECT_EQ(Error("name: x\ngame: nav5x5\nalice:\n  regularizer: [action, entropy]\n"),
            "s.yaml:4:25: alice.regularizer: expected none, action or state, got \"entropy\"");
  EXPECT_EQ(Error("name: x\ngame: nav5x5\nalice:\n  base_policy: [prior, bayes]\n"),
            "s.yaml:4:24: alice.base_policy: expected prior or posterior, got \"bayes\"");
  EXPECT_EQ(Error("name: x\ngame: nav5x5\nalice:\n  steps: -10\n"),
            "s.yaml:4:10: alice.steps: must be in [1, 1000000000], got -10");
  EXPECT_EQ(Error("name: x\ngame: chess\nalice:\n  beta: 0\n"),
            "s.yaml:2:7: game: unknown game 'chess' (built-in: nav5x5, keydoor; or a map file)");
  EXPECT_EQ(Error("name: x\ngame: maps/mine.txt\nalice:\n  beta: 0\n"),
            "s.yaml:2:7: game: map file 'maps/mine.txt' was not sent with the sweep");
  EXPECT_EQ(Error("game: nav5x5\nalice:\n  beta: 0\n"), "s.yaml:1:1: name: required");
  EXPECT_EQ(Error("name: x\ngame: nav5x5\nalice:\n  seeds: [1, 2, 1]\n"),
            "s.yaml:4:17: alice.seeds: seed 1 repeated");
  EXPECT_EQ(Error("name: x\ngame: nav5x5\nalice:\n  beta: 0\nbob:\n  per_alice: lots\n"),
            "s.yaml:6:14: bob.per_alice: expected a count in [0, 100000]");
  EXPECT_EQ(Error("name: x\ngame: nav5x5\nalice:\n  beta: [0\n").substr(0, 14), "s.yaml:5:1: sy");
  EXPECT_EQ(
      Error("name: x\ngame: nav5x5\nalice:\n  beta: [0.1, 0.2]\n  seeds: 3\nbob:\n  per_alice: 10\n", 50),
      "s.yaml:1:1: sweep: expands to 66 jobs, more than the limit of 50");
}

TEST(Sweep, MapFilesTravelWithTheSweep) {
  const std::map<std::string, std::string> files = {{"mine.txt", "name: mine\nmap:\nG0 . S . G1\n"}};
  auto plan = ExpandSweep("name: x\ngame: mine.txt\nalice:\n  beta: 0\n  steps: 10\n", "s.yaml", files,
                          SweepLimits());
  ASSERT_TRUE(plan.ok()) << plan.status();
  const auto job = nlohmann::json::parse(plan->alices[0].config_json);
  EXPECT_EQ(job["game"], "mine");
  EXPECT_TRUE(job.contains("map"));
  // Seeds of a map's jobs (the map's text is in each document), and their Bobs.
  auto seeded = ExpandSweep(
      "name: x\ngame: mine.txt\nalice:\n  beta: [0, 0.5]\n  seeds: [3, 1, 2]\n"
      "bob:\n  per_alice: 2\n",
      "s.yaml", files, SweepLimits());
  ASSERT_TRUE(seeded.ok()) << seeded.status();
  ASSERT_EQ(seeded->alices.size(), 6u);
  ExpectEachAliceIsWhatParsingItAloneGives(*seeded);
  ASSERT_EQ(seeded->bobs.size(), 12u);
  for (size_t i = 0; i < seeded->bobs.size(); ++i) {
    EXPECT_EQ(seeded->bobs[i].alice, i / 2);
    EXPECT_EQ(seeded->bobs[i].config_json, seeded->bobs[i % 2].config_json);
    EXPECT_EQ(nlohmann::json::parse(seeded->bobs[i].config_json)["seed"], 1 + i % 2);
  }
  const std::map<std::string, std::string> bad = {{"bad.txt", "map:\nG0 Q G1\n"}};
  auto err = ExpandSweep("name: x\ngame: bad.txt\nalice:\n  beta: 0\n", "s.yaml", bad, SweepLimits());
  EXPECT_EQ(std::string(err.status().message()),
            "s.yaml:2:7: game: bad.txt:2: column 2: unknown cell 'Q' (known: . X M A B S Gk Dk ak bk)");
}

}  // namespace
}  // namespace tells
