// Observer jobs through the real service: added to a finished sweep without retraining
// anyone, shown on their Alice's row, and what a worker computes is what any run gives.
#include <gtest/gtest.h>

#include <algorithm>
#include <string>

#include "common/job/job.h"
#include "nlohmann/json.hpp"
#include "tests/integration/harness.h"
#include "tests/integration/service_helpers.h"
#include "worker/job/run.h"

namespace tells::testing {
namespace {

using json = nlohmann::json;

TEST(Observer, AFinishedSweepGainsObserversWithoutRetrainingAnyone) {
  Stack s("observer");
  s.StartCoordinator();
  s.StartWorker("w", 2);
  const std::string plain = s.Write("small.yaml", kSmall);
  ASSERT_EQ(s.Tells({"submit", "--wait", plain}).code, 0);
  const std::vector<std::string> before = Digests(s.db());
  ASSERT_EQ(before.size(), 6u);

  // The same sweep asking for observers: its 6 jobs are reused, 2 observers are new.
  const std::string with =
      s.Write("observed.yaml", std::string(kSmall) + "observer:\n  eval_episodes: 4000\n");
  const auto submit = s.Tells({"submit", "--wait", with});
  ASSERT_EQ(submit.code, 0) << submit.out << submit.err;
  EXPECT_NE(submit.out.find("8 jobs (6 reused"), std::string::npos) << submit.out;
  EXPECT_NE(submit.out.find("done 8/8"), std::string::npos) << submit.out;
  std::vector<std::string> after = Digests(s.db());
  ASSERT_EQ(after.size(), 8u);
  for (const std::string& row : before)
    EXPECT_NE(std::find(after.begin(), after.end(), row), after.end()) << row;

  const auto results = s.Tells({"results", "2", "--format", "json"});
  ASSERT_EQ(results.code, 0) << results.err;
  const json rows = json::parse(results.out);
  int observers = 0;
  for (const auto& r : rows) {
    if (r["role"] == "alice") {
      EXPECT_TRUE(r["metrics"].contains("bayes_normalized_length")) << r.dump();
      EXPECT_TRUE(r["metrics"].contains("bob_over_bayes")) << r.dump();
      continue;
    }
    if (r["role"] != "observer") continue;
    ++observers;
    const json& m = r["metrics"];
    EXPECT_EQ(m["episodes"], 4000.0);
    EXPECT_LE(m["oracle_normalized_length"].get<double>(), m["bayes_normalized_length"].get<double>());
    EXPECT_GE(m["observer_steps_to_90"].get<double>(), 0.0);
    const int alice = r["alice_job"].get<int>();
    EXPECT_EQ(r["beta"], rows[alice - 1]["beta"]);

    // The observer again, here, from his Alice's stored policy: the same numbers.
    const auto policy = s.Tells({"policy", std::to_string(alice), "--format", "json"});
    ASSERT_EQ(policy.code, 0) << policy.err;
    const json job = {{"role", "observer"},
                      {"game", "nav5x5"},
                      {"seed", 1},
                      {"eval_episodes", 4000},
                      {"alice_policy", json::parse(policy.out)}};
    auto spec = ParseJob(job, "observer", ".");
    ASSERT_TRUE(spec.ok()) << spec.status();
    auto local = RunJob(*spec);
    ASSERT_TRUE(local.ok()) << local.status();
    for (const auto& metric : local->metrics())
      EXPECT_EQ(m[metric.name()].get<double>(), metric.value()) << metric.name();
  }
  EXPECT_EQ(observers, 2);

  const auto grouped = s.Tells({"results", "2", "--group-by", "role,beta", "--format", "csv"});
  ASSERT_EQ(grouped.code, 0) << grouped.err;
  EXPECT_NE(grouped.out.find("observer,0.025,1,"), std::string::npos) << grouped.out;
}

TEST(Observer, ABadObserverSectionIsRefusedWithItsPlace) {
  Stack s("observer-bad");
  s.StartCoordinator();
  const auto r = s.Tells({"submit", s.Write("bad.yaml", std::string(kSmall) + "observer:\n  hidden: 3\n")});
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("observer.hidden: unknown field"), std::string::npos) << r.err;
  const auto maybe = s.Tells({"submit", s.Write("bad2.yaml", std::string(kSmall) + "observer: maybe\n")});
  EXPECT_NE(maybe.code, 0);
  EXPECT_NE(maybe.err.find("observer: expected true, false or a mapping"), std::string::npos) << maybe.err;
  EXPECT_TRUE(Query(s.db(), "SELECT id FROM jobs").empty());
}

}  // namespace
}  // namespace tells::testing
