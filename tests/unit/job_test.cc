// Jobs as JSON: validation before training, byte-identical results, the worker binary.
#include "worker/job/configs.h"
#include "worker/job/run.h"

#include <gtest/gtest.h>

#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

#include "common/base/files.h"
#include "common/base/sha256.h"
#include "common/base/strings.h"
#include "common/base/version.h"
#include "common/job/metrics.h"

namespace tells {
namespace {

using json = nlohmann::json;

std::string Error(const json& j) {
  auto spec = ParseJob(j, "job.json", ".");
  EXPECT_FALSE(spec.ok()) << j.dump();
  if (spec.ok()) return "";
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument);
  return std::string(spec.status().message());
}

json SmallAlice() {
  return {{"role", "alice"}, {"game", "nav5x5"}, {"regularizer", "action"},
          {"beta", 0.025},   {"seed", 1},        {"steps", 5000}};
}

TEST(Job, InvalidValuesAreRejectedWithTheField) {
  auto with = [](const char* key, json v) {
    json j = SmallAlice();
    j[key] = std::move(v);
    return j;
  };
  EXPECT_EQ(Error(with("steps", -5)), "job.json: steps: must be in [1, 1000000000], got -5");
  EXPECT_EQ(Error(with("beta", std::nan(""))), "job.json: beta: must be a finite number");
  EXPECT_EQ(Error(with("beta", "0.1")), "job.json: beta: expected a number, got string");
  EXPECT_EQ(Error(with("regularizer", "entropy")),
            "job.json: regularizer: expected none, action or state, got \"entropy\"");
  EXPECT_EQ(Error(with("steps", 1.5)), "job.json: steps: expected an integer, got 1.5");
  EXPECT_EQ(Error(with("gamma", 1.2)), "job.json: gamma: must be in [0, 1], got 1.2");
  EXPECT_EQ(Error(with("lr", 0)), "job.json: lr: must be in (0, 10], got 0");
  EXPECT_EQ(Error(with("base_policy", "bayes")),
            "job.json: base_policy: expected prior or posterior, got \"bayes\"");
  EXPECT_EQ(Error(with("base_policy", 1)), "job.json: base_policy: expected a string, got integer");
  EXPECT_EQ(Error(with("info_in_return", 1)),
            "job.json: info_in_return: expected true or false, got integer");
  EXPECT_NE(Error(with("betta", 0.1)).find("job.json: betta: unknown field for a alice job"),
            std::string::npos);
  EXPECT_NE(Error(with("game", "chess")).find("unknown game 'chess'"), std::string::npos);
  EXPECT_NE(Error(with("game", "no/such/map.txt")).find("cannot open file"), std::string::npos);
  EXPECT_NE(Error(with("map", "map:\nG0 Q G1\n")).find("job.json: map:2: column 2: unknown cell 'Q'"),
            std::string::npos);
  EXPECT_EQ(Error(json{{"game", "nav5x5"}}), "job.json: role: required");
  EXPECT_EQ(Error(json{{"role", "carol"}, {"game", "nav5x5"}}),
            "job.json: role: expected alice, bob or observer, got \"carol\"");
  EXPECT_EQ(Error(json::array()), "job.json: a job must be a JSON object");
}

TEST(Job, BobPolicyShapeIsChecked) {
  json bob = {{"role", "bob"}, {"game", "nav5x5"}, {"seed", 1}};
  EXPECT_NE(Error(bob).find("needs exactly one of alice_policy and alice_policy_file"), std::string::npos);
  json pi = json::array();
  for (int g = 0; g < 2; ++g) {
    json rows = json::array();
    for (int s = 0; s < 24; ++s) rows.push_back({0.2, 0.2, 0.2, 0.2, 0.2});  // one state short
    pi.push_back(rows);
  }
  bob["alice_policy"] = {{"pi", pi}};
  EXPECT_EQ(Error(bob), "job.json: alice_policy: pi[0] must have 25 states, has 24");
  bob["alice_policy"]["pi"][0].push_back({0.5, 0.5, 0.5, 0.0, 0.0});
  bob["alice_policy"]["pi"][1].push_back({0.2, 0.2, 0.2, 0.2, 0.2});
  EXPECT_EQ(Error(bob), "job.json: alice_policy: pi[0][24] sums to 1.5, not 1");
  bob["game"] = "keydoor";
  EXPECT_EQ(Error(bob), "job.json: alice_policy: pi[0] must have 80 states, has 25");
  bob["game"] = "nav5x5";
  bob["alice_policy"]["pi"][0][24] = {0.2, 0.2, 0.2, 0.2, 0.2};
  EXPECT_TRUE(ParseJob(bob, "job.json", ".").ok());
}

TEST(Job, DefaultsAreFilledAndKeyDependsOnConfig) {
  const JobSpec a = *ParseJob(SmallAlice(), "a", ".");
  EXPECT_EQ(a.normalized["gamma"], 0.8);
  EXPECT_EQ(a.normalized["entropy_end"], 0.005);
  EXPECT_EQ(a.normalized["max_episode_steps"], 100);
  EXPECT_EQ(a.key.size(), 64u);
  json other = SmallAlice();
  other["seed"] = 2;
  EXPECT_NE(ParseJob(other, "b", ".")->key, a.key);
  json same = SmallAlice();
  same["gamma"] = 0.8;  // an explicit default is the same job
  EXPECT_EQ(ParseJob(same, "c", ".")->key, a.key);
  // The paper's base policy is the job without the field, as before the option existed.
  same["base_policy"] = "prior";
  const JobSpec prior = *ParseJob(same, "d", ".");
  EXPECT_EQ(prior.key, a.key);
  EXPECT_FALSE(prior.normalized.contains("base_policy"));
  json posterior = SmallAlice();
  posterior["base_policy"] = "posterior";
  const JobSpec p = *ParseJob(posterior, "e", ".");
  EXPECT_NE(p.key, a.key);
  EXPECT_EQ(p.normalized["base_policy"], "posterior");
  EXPECT_EQ(AliceConfigOf(p).base_policy, BasePolicy::kPosterior);
}

// A result's canonical bytes (its digest is over them with the digest left out).
std::string Bytes(const v1::Result& r) { return r.SerializeAsString(); }
json AsJson(const v1::Result& r) { return json::parse(ResultJson(r).dump()); }

TEST(Job, SameJobSameBytesAlsoOnTwoThreadsAtOnce) {
  const JobSpec alice = *ParseJob(SmallAlice(), "a", ".");
  const std::string first = Bytes(*RunJob(alice));
  EXPECT_EQ(Bytes(*RunJob(alice)), first);
  const json result = AsJson(*RunJob(alice));
  EXPECT_EQ(result["key"], alice.key);
  EXPECT_TRUE(result.contains("policy"));
  EXPECT_TRUE(result["metrics"].contains("i_action_bits"));

  json bob = {{"role", "bob"}, {"game", "nav5x5"},     {"seed", 4},
              {"steps", 5000}, {"eval_episodes", 500}, {"alice_policy", result["policy"]}};
  const JobSpec bob_spec = *ParseJob(bob, "b", ".");
  const std::string bob_first = Bytes(*RunJob(bob_spec));
  const json observer = {{"role", "observer"},
                         {"game", "nav5x5"},
                         {"seed", 2},
                         {"eval_episodes", 3000},
                         {"alice_policy", result["policy"]}};
  const JobSpec observer_spec = *ParseJob(observer, "o", ".");
  const std::string observer_first = Bytes(*RunJob(observer_spec));
  std::string t1, t2, t3, t4;
  std::thread a([&] { t1 = Bytes(*RunJob(alice)); });
  std::thread b([&] { t2 = Bytes(*RunJob(bob_spec)); });
  std::thread c([&] { t3 = Bytes(*RunJob(bob_spec)); });
  std::thread d([&] { t4 = Bytes(*RunJob(observer_spec)); });
  a.join();
  b.join();
  c.join();
  d.join();
  EXPECT_EQ(t1, first);
  EXPECT_EQ(t2, bob_first);
  EXPECT_EQ(t3, bob_first);
  EXPECT_EQ(t4, observer_first);
  EXPECT_EQ(AsJson(*RunJob(bob_spec))["job"]["alice_policy_digest"], result["policy"]["digest"]);
}

// Results are bytes that stay put: a change to what a job of this training version gives
// (its numbers, their order, the message's layout) changes these digests. If the change
// is meant, it comes with a new kTrainingVersion (job keys, and so the result cache,
// depend on it) and the new digests here.
TEST(Job, ThisTrainingVersionWritesTheseBytes) {
  ASSERT_EQ(kTrainingVersion, "tells-train/3");
  const v1::Result alice = *RunJob(*ParseJob(SmallAlice(), "a", "."));
  EXPECT_EQ(alice.digest(), "888a1fcf306bd941b61d2421c140a2e7916e6b4e23e2be92030f260eb282e533");
  const json bob = {{"role", "bob"}, {"game", "nav5x5"},     {"seed", 4},
                    {"steps", 5000}, {"eval_episodes", 500}, {"alice_policy", AsJson(alice)["policy"]}};
  EXPECT_EQ(RunJob(*ParseJob(bob, "b", "."))->digest(),
            "0a41bf1f4d58f42104f009f211163ce7cad93bf20a72b86598d25023718005bc");
  const json observer = {{"role", "observer"},
                         {"game", "nav5x5"},
                         {"seed", 2},
                         {"eval_episodes", 3000},
                         {"alice_policy", AsJson(alice)["policy"]}};
  EXPECT_EQ(RunJob(*ParseJob(observer, "o", "."))->digest(),
            "adca67244644fc340201495b5fda1e940dbee415b823d61dc1313a4715ba34d5");
  // The digest is that of the message without it, and the message checks.
  v1::Result without = alice;
  without.clear_digest();
  EXPECT_EQ(Sha256Hex(without.SerializeAsString()), alice.digest());
  EXPECT_TRUE(CheckResult(alice).ok()) << CheckResult(alice);
  // A curve's points are floats: its JSON form shows each in its shortest form.
  const json curves = AsJson(alice)["curves"];
  ASSERT_TRUE(curves.contains("step"));
  for (const auto& [name, series] : curves.items()) {
    for (const auto& v : series) {
      char buf[32];
      const auto end = std::to_chars(buf, buf + sizeof buf, static_cast<float>(v.get<double>())).ptr;
      ASSERT_EQ(std::strtod(std::string(buf, end).c_str(), nullptr), v.get<double>()) << name;
    }
  }
}

// A result whose metrics are out of range, unknown or not finite is refused even with
// its digest made anew (the digest is a plain SHA-256: anyone can recompute it).
TEST(Job, MetricsOutsideTheirRangesAreRefused) {
  const v1::Result alice = *RunJob(*ParseJob(SmallAlice(), "a", "."));
  for (const auto& m : alice.metrics()) EXPECT_TRUE(CheckMetric(m.name(), m.value()).ok()) << m.name();
  auto forged = [&](const std::string& name, double value) {
    v1::Result r = alice;
    bool found = false;
    for (auto& m : *r.mutable_metrics()) {
      if (m.name() == name) {
        m.set_value(value);
        found = true;
      }
    }
    if (!found) {
      auto* m = r.add_metrics();
      m->set_name(name);
      m->set_value(value);
    }
    SignResult(&r);
    return CheckResult(r);
  };
  const absl::Status reward = forged("exact_reward", 123.456);
  EXPECT_EQ(reward.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(reward.message().find("metric exact_reward is 123.456, outside its range"), std::string::npos)
      << reward;
  EXPECT_FALSE(forged("exact_success", 1.5).ok());
  EXPECT_FALSE(forged("i_action_bits", -0.5).ok());
  EXPECT_FALSE(forged("mean_length", std::nan("")).ok());
  EXPECT_NE(forged("made_up", 1).message().find("not one a job reports"), std::string::npos);
  EXPECT_TRUE(forged("exact_success", 1.0).ok());  // the ends of a range are in it
}

// The metrics of a result as text: "name=value" lines in name order, each value in its
// shortest round-trip form.
std::string MetricsText(const json& metrics) {
  std::string out;
  for (const auto& [name, value] : metrics.items())
    out += Cat(name, "=", ShortestNumber(value.get<double>()), "\n");
  return out;
}

// What the jobs compute, whatever carries it: the metrics (every digit) and the policy's
// digest of a small Alice and her Bob stay those of earlier releases.
TEST(Job, MetricsAndPoliciesAreThoseOfEarlierReleases) {
  const json alice = AsJson(*RunJob(*ParseJob(SmallAlice(), "a", ".")));
  EXPECT_EQ(alice["policy"]["digest"], "ae3be802f67dfc101154f57204201ffab7cf40e84b4a040c6adbf8fecdb68ec5");
  EXPECT_EQ(Sha256Hex(MetricsText(alice["metrics"])),
            "4c39cf5761bad03166273e0e4c313c84c461d1851329d0ac50672625bd248198");
  const json bob = {{"role", "bob"}, {"game", "nav5x5"},     {"seed", 4},
                    {"steps", 5000}, {"eval_episodes", 500}, {"alice_policy", alice["policy"]}};
  EXPECT_EQ(Sha256Hex(MetricsText(AsJson(*RunJob(*ParseJob(bob, "b", ".")))["metrics"])),
            "06fe38b0b68551a4eb8b00c5d9b3c387655d0df061c8585bfe76fac0a4d8e28c");
}

// A policy's digest is that of its pi as JSON text: nested arrays, numbers as the JSON
// writer writes them (integral ones as 1.0, tiny ones with an exponent).
TEST(Job, APolicyDigestIsThatOfItsPiAsJson) {
  std::vector<double> pi = {1.0, 0.0, 0.5, 0.25, 0.25, 1e-300,  0.1,     0.2, 0.3, 0.4 - 1e-300,
                            0.2, 0.2, 0.2, 0.2,  0.2,  1.0 / 3, 2.0 / 3, 0.0, 0.0, 0.0};
  nlohmann::ordered_json nested = nlohmann::ordered_json::array();
  for (int g = 0; g < 2; ++g) {
    nlohmann::ordered_json rows = nlohmann::ordered_json::array();
    for (int s = 0; s < 2; ++s) {
      nlohmann::ordered_json row = nlohmann::ordered_json::array();
      for (int a = 0; a < kNumActions; ++a) row.push_back(pi[(g * 2 + s) * kNumActions + a]);
      rows.push_back(row);
    }
    nested.push_back(rows);
  }
  EXPECT_EQ(PolicyDigest(pi, 2, 2), Sha256Hex(nested.dump()));
  EXPECT_NE(nested.dump().find("[[[1.0,0.0,0.5"), std::string::npos);
}

TEST(Job, CustomMapFileIsEmbedded) {
  json j = SmallAlice();
  j["game"] = "test_map.txt";
  const JobSpec spec = *ParseJob(j, "job.json", TELLS_TEST_DATA);
  EXPECT_EQ(spec.normalized["game"], "testmap");
  ASSERT_TRUE(spec.normalized.contains("map"));
  EXPECT_EQ(spec.normalized["max_episode_steps"], 50);
  // The same map given inline is the same job.
  json inline_job = SmallAlice();
  inline_job["game"] = "testmap";
  inline_job["map"] = spec.normalized["map"];
  EXPECT_EQ(ParseJob(inline_job, "inline", ".")->key, spec.key);
  EXPECT_TRUE(RunJob(spec).ok());
}

// The worker binary, run twice on the same job file, writes the same bytes as RunJob.
TEST(WorkerOnce, BinaryWritesTheSameBytes) {
  const std::string dir = ::testing::TempDir();
  const std::string job = dir + "/once_job.json";
  std::ofstream(job) << SmallAlice().dump();
  const std::string out1 = dir + "/once_r1.json", out2 = dir + "/once_r2.json";
  ASSERT_EQ(std::system((std::string(TELLS_WORKER_BIN) + " once " + job + " --out " + out1).c_str()), 0);
  ASSERT_EQ(std::system((std::string(TELLS_WORKER_BIN) + " once " + job + " --out " + out2).c_str()), 0);
  const auto r1 = ReadFile(out1);
  const auto r2 = ReadFile(out2);
  ASSERT_TRUE(r1.ok() && r2.ok());
  EXPECT_EQ(*r1, *r2);
  EXPECT_EQ(*r1, ResultJson(*RunJob(*ParseJob(SmallAlice(), "a", "."))).dump() + "\n");

  // Bad input: exit code 2 and a message naming the field; nothing written.
  const std::string bad = dir + "/once_bad.json";
  std::ofstream(bad) << R"({"role": "alice", "game": "nav5x5", "steps": -1})";
  const std::string out3 = dir + "/once_r3.json";
  const int rc = std::system(
      (std::string(TELLS_WORKER_BIN) + " once " + bad + " --out " + out3 + " 2>" + dir + "/once_err.txt")
          .c_str());
  EXPECT_EQ(WEXITSTATUS(rc), 2);
  const auto err = ReadFile(dir + "/once_err.txt");
  ASSERT_TRUE(err.ok());
  EXPECT_NE(err->find("steps: must be in"), std::string::npos);
  EXPECT_FALSE(std::ifstream(out3).good());
}

}  // namespace
}  // namespace tells

namespace tells {
namespace {

// Job keys are what resubmitting a sweep reuses results by: these are the keys earlier
// releases gave (the paper's jobs among them), and must never change by accident.
TEST(Job, KeysAreThoseOfEarlierReleases) {
  auto key = [](const json& j) {
    auto spec = ParseJob(j, "pinned", TELLS_TEST_DATA);
    EXPECT_TRUE(spec.ok()) << spec.status();
    return spec.ok() ? spec->key : std::string();
  };
  json nav = json::parse(
      R"({"adam_beta1":0.9,"adam_beta2":0.999,"adam_eps":1e-08,"beta":0.025,"entropy_end":0.005,"entropy_start":0.5,)"
      R"("game":"nav5x5","gamma":0.8,"info_in_return":true,"init_std":0.1,"iw_clip":10.0,"lr":0.025,)"
      R"("max_episode_steps":100,"regularizer":"action","role":"alice","seed":1,"steps":100000,"value_weight":0.5})");
  EXPECT_EQ(key(nav), "d787a51b89cb9f3514cbb8e531c7af59387d1217513191f894ac32903f634bb6");
  EXPECT_EQ(key(json{{"role", "alice"}, {"game", "nav5x5"}, {"beta", 0.025}, {"seed", 1}}),
            "d787a51b89cb9f3514cbb8e531c7af59387d1217513191f894ac32903f634bb6");
  EXPECT_EQ(key(json{{"role", "alice"},
                     {"game", "keydoor"},
                     {"regularizer", "action"},
                     {"beta", -0.25},
                     {"info_in_return", false},
                     {"seed", 3},
                     {"steps", 250000}}),
            "574304c551b67d30e86e41749d7b00d9ba7033a75a71a6c8f6a76e6dde2251af");
  EXPECT_EQ(key(json{{"role", "alice"}, {"game", "nav5x5"}, {"base_policy", "posterior"}, {"seed", 2}}),
            "2d5b9d47964cb8afe63605d13ffa81a48fbf76844bf45e8f36e4a78f39bc5d53");
  EXPECT_EQ(key(json{{"role", "alice"}, {"game", "test_map.txt"}, {"regularizer", "state"}, {"seed", 4}}),
            "292dfb1da7b3a88f9d550eb90587ac53f87ee2f36b559a54f018e3addeb218de");
  json pi = json::array();
  for (int g = 0; g < 2; ++g) {
    pi.push_back(json::array());
    for (int s = 0; s < 80; ++s) pi[g].push_back({0.2, 0.2, 0.2, 0.2, 0.2});
  }
  EXPECT_EQ(key(json{{"role", "bob"}, {"game", "keydoor"}, {"seed", 10}, {"alice_policy", {{"pi", pi}}}}),
            "c03178b46489e887adc4df0eb22d293ceea32c7b9b4758545017fc227c00d1c0");
  EXPECT_EQ(key(json{{"role", "bob"},
                     {"game", "keydoor"},
                     {"seed", 1},
                     {"hidden", 64},
                     {"entropy_start", 0.05},
                     {"alice_policy", {{"pi", pi}}}}),
            "cded28bcf2dc0eb1fff87e7ac43fe06d6b8b9585c84b5023592d04db4f58aa00");
}

}  // namespace
}  // namespace tells
