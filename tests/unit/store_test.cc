// One contract suite for both stores, after the pattern of Ray's store client tests.
#include "server/store.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cctype>
#include <chrono>
#include <filesystem>
#include <thread>

#include "common/base/sha256.h"
#include "common/base/strings.h"
#include "common/job/result.h"
#include "server/sqlite_schema.h"
#include "tests/unit/store_helpers.h"

namespace tells {
namespace {

class StoreContract : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    if (GetParam() == "sqlite") {
      std::string name = ::testing::UnitTest::GetInstance()->current_test_info()->name();
      for (char& ch : name) ch = ch == '/' ? '_' : ch;
      path_ = FreshDbPath(name);
      store_ = *OpenSqliteStore(path_);
    } else {
      store_ = NewMemoryStore();
    }
  }
  void Reopen() {
    if (GetParam() != "sqlite") return;
    store_.reset();
    store_ = *OpenSqliteStore(path_);
  }
  std::string path_;
  std::unique_ptr<Store> store_;
};

TEST_P(StoreContract, AppliesAndLoadsEverything) {
  ASSERT_TRUE(store_->Apply(SweepWithJobs(1, 1, 3)).ok());
  Batch b;
  b.workers.push_back(WorkerRow{"w-1", "w", 2, 10, 20, 0, 0, "", 0, ""});
  ASSERT_TRUE(store_->Apply(b).ok());
  Reopen();
  auto snap = *store_->Load();
  ASSERT_EQ(snap.sweeps.size(), 1u);
  EXPECT_EQ(snap.sweeps[0].yaml, "name: s");
  ASSERT_EQ(snap.jobs.size(), 3u);
  EXPECT_EQ(snap.jobs[2].key, "k3");
  ASSERT_EQ(snap.workers.size(), 1u);
  EXPECT_EQ(snap.workers[0].slots, 2);
  EXPECT_EQ(store_->MaxIds()->first, 1);
  EXPECT_EQ(store_->MaxIds()->second, 3);
}

TEST_P(StoreContract, AForgottenWorkerIsKeptWithWhenItWasForgotten) {
  Batch b;
  b.workers.push_back(WorkerRow{"w-2", "w", 1, 30, 40, 5, 0, "", 0, ""});
  b.workers.push_back(WorkerRow{"w-1", "w", 2, 10, 20, 0, 0, "", 0, ""});
  ASSERT_TRUE(store_->Apply(b).ok());
  Batch forget;
  forget.workers.push_back(WorkerRow{"w-1", "w", 2, 10, 25, 3, 9000, "", 0, ""});
  ASSERT_TRUE(store_->Apply(forget).ok());
  Reopen();
  const auto listed = store_->GetWorkers(100);
  ASSERT_TRUE(listed.ok());
  const std::vector<WorkerRow>& workers = listed->rows;
  ASSERT_EQ(workers.size(), 2u);
  EXPECT_EQ(workers[0].id, "w-1");  // registration order
  EXPECT_EQ(workers[0].last_seen_ms, 25);
  EXPECT_EQ(workers[0].completed, 3);
  EXPECT_EQ(workers[0].forgotten_ms, 9000);
  EXPECT_EQ(workers[1].forgotten_ms, 0);
  EXPECT_EQ(listed->forgotten_left_out, 0);
  // The snapshot leaves the forgotten one out but counts its number, so that a restarted
  // coordinator neither holds the rows of every worker ever registered nor hands it out.
  Batch later;
  later.workers.push_back(WorkerRow{"w-7", "w", 1, 50, 60, 0, 9500, "", 0, ""});
  later.workers.push_back(WorkerRow{"odd-name-x", "odd-name-x", 1, 55, 60, 0, 0, "", 0, ""});
  ASSERT_TRUE(store_->Apply(later).ok());
  const auto snap = store_->Load();
  ASSERT_TRUE(snap.ok());
  ASSERT_EQ(snap->workers.size(), 2u);
  EXPECT_EQ(snap->workers[0].id, "w-2");
  EXPECT_EQ(snap->workers[1].id, "odd-name-x");
  EXPECT_EQ(snap->max_worker_number, 7);
}

// A listing of forgotten workers is bounded: every tracked worker, and the most recently
// registered forgotten ones up to the limit, with the count of those left out.
TEST_P(StoreContract, WorkersListTheTrackedOnesAndTheLatestForgottenOnes) {
  Batch b;
  for (int i = 1; i <= 6; ++i) {
    // w-1..w-6 registered at 10..60; w-2, w-3, w-5 and w-6 forgotten.
    const bool forgotten = i != 1 && i != 4;
    b.workers.push_back(
        WorkerRow{Cat("w-", i), "w", 1, 10 * i, 10 * i + 5, 0, forgotten ? 1000 : 0, "", 0, ""});
  }
  ASSERT_TRUE(store_->Apply(b).ok());
  auto ids = [&](size_t limit, int64_t* left_out) {
    std::vector<std::string> out;
    const auto listed = store_->GetWorkers(limit);
    EXPECT_TRUE(listed.ok()) << listed.status();
    if (!listed.ok()) return out;
    for (const auto& w : listed->rows) out.push_back(w.id);
    *left_out = listed->forgotten_left_out;
    return out;
  };
  int64_t left_out = -1;
  EXPECT_EQ(ids(2, &left_out), (std::vector<std::string>{"w-1", "w-4", "w-5", "w-6"}));
  EXPECT_EQ(left_out, 2);
  EXPECT_EQ(ids(0, &left_out), (std::vector<std::string>{"w-1", "w-4"}));
  EXPECT_EQ(left_out, 4);
  EXPECT_EQ(ids(10, &left_out), (std::vector<std::string>{"w-1", "w-2", "w-3", "w-4", "w-5", "w-6"}));
  EXPECT_EQ(left_out, 0);
}

TEST(WorkerNumber, IsTheNumberAfterTheLastDash) {
  EXPECT_EQ(WorkerNumber("gpu-box-12"), 12);
  EXPECT_EQ(WorkerNumber("worker-1"), 1);
  EXPECT_EQ(WorkerNumber("no-number-x"), 0);
  EXPECT_EQ(WorkerNumber("nodash"), 0);
  EXPECT_EQ(WorkerNumber("trailing-"), 0);
  EXPECT_EQ(WorkerNumber("w-1234567890123456789"), 0);  // more digits than an id has
}

TEST_P(StoreContract, JobUpdatesReplaceStateButNotConfig) {
  ASSERT_TRUE(store_->Apply(SweepWithJobs(1, 1, 1)).ok());
  Batch b;
  JobRow j = store_->Load()->jobs[0];
  j.state = JobState::kLeased;
  j.lease_id = 7;
  j.worker = "w-1";
  j.config_json = "{\"changed\": true}";
  b.jobs.push_back(j);
  ASSERT_TRUE(store_->Apply(b).ok());
  Reopen();
  const JobRow got = store_->Load()->jobs[0];
  EXPECT_EQ(got.state, JobState::kLeased);
  EXPECT_EQ(got.lease_id, 7);
  EXPECT_EQ(got.worker, "w-1");
  EXPECT_EQ(got.config_json, "");  // Load leaves documents in the store
  EXPECT_EQ(*store_->GetJobConfig(1), "{}");
  EXPECT_EQ(store_->GetSweepJobConfigs(1, 1, 1)->at(1), "{}");
  EXPECT_EQ(store_->GetJobConfig(99).status().code(), absl::StatusCode::kNotFound);
}

TEST_P(StoreContract, AJobsNewKeyIsStored) {
  // A Bob's key is known only once her Alice's policy is: the job row changes its key.
  ASSERT_TRUE(store_->Apply(SweepWithJobs(1, 1, 2)).ok());
  Batch b;
  JobRow j = store_->Load()->jobs[1];  // the row inserted last
  j.key = "bob-key";
  j.state = JobState::kLeased;
  b.jobs.push_back(j);
  ASSERT_TRUE(store_->Apply(b).ok());
  Reopen();
  auto jobs = store_->Load()->jobs;
  EXPECT_EQ(jobs[0].key, "k1");
  EXPECT_EQ(jobs[1].key, "bob-key");
  EXPECT_EQ(jobs[1].state, JobState::kLeased);
  // A row inserted earlier, and a row inserted and changed in one batch.
  Batch c;
  jobs[0].key = "first-key";
  c.jobs.push_back(jobs[0]);
  Batch more = SweepWithJobs(1, 3, 1);
  more.jobs[0].key = "fresh-key";
  c.jobs.push_back(more.jobs[0]);
  more.jobs[0].key = "fresh-key-2";
  c.jobs.push_back(more.jobs[0]);
  ASSERT_TRUE(store_->Apply(c).ok());
  Reopen();
  jobs = store_->Load()->jobs;
  ASSERT_EQ(jobs.size(), 3u);
  EXPECT_EQ(jobs[0].key, "first-key");
  EXPECT_EQ(jobs[2].key, "fresh-key-2");
}

TEST_P(StoreContract, ResultsAreInsertedOnce) {
  ASSERT_TRUE(store_->Apply(SweepWithJobs(1, 1, 1)).ok());
  Batch b;
  b.policies.emplace_back("p1", "{\"pi\": []}");
  b.results.push_back(ResultRow{"k1", "d1", {{"m", 1.5}}, "{}", "p1", 5});
  ASSERT_TRUE(store_->Apply(b).ok());
  Batch again;
  again.results.push_back(ResultRow{"k1", "d2", {{"m", 9.0}}, "{}", "", 6});  // a retried completion
  ASSERT_TRUE(store_->Apply(again).ok());
  Reopen();
  auto r = *store_->GetResult("k1");
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->digest, "d1");
  EXPECT_EQ(r->metrics.at("m"), 1.5);
  EXPECT_EQ(r->policy_digest, "p1");
  EXPECT_EQ(**store_->GetPolicy("p1"), "{\"pi\": []}");
  EXPECT_FALSE(store_->GetResult("nope")->has_value());
  EXPECT_TRUE(*store_->HasResult("k1"));
  EXPECT_FALSE(*store_->HasResult("nope"));
  EXPECT_FALSE(store_->GetPolicy("nope")->has_value());
}

TEST_P(StoreContract, ManyKeysAndDocumentsAreReadAtOnceInOrder) {
  Batch jobs = SweepWithJobs(1, 1, 3);
  for (auto& j : jobs.jobs) j.config_json = "{\"job\": " + std::to_string(j.id) + "}";
  ASSERT_TRUE(store_->Apply(jobs).ok());
  Batch b;
  b.results.push_back(ResultRow{"k1", "d1", {}, "{}", "", 5});
  b.results.push_back(ResultRow{"k3", "d3", {}, "{}", "", 5});
  ASSERT_TRUE(store_->Apply(b).ok());
  Reopen();
  auto has = store_->HasResults({"k3", "nope", "k1", "k1"});
  ASSERT_TRUE(has.ok()) << has.status();
  EXPECT_EQ(*has, (std::vector<bool>{true, false, true, true}));
  EXPECT_TRUE(store_->HasResults({})->empty());
  auto docs = store_->GetJobConfigs({3, 1});
  ASSERT_TRUE(docs.ok()) << docs.status();
  EXPECT_EQ(*docs, (std::vector<std::string>{"{\"job\": 3}", "{\"job\": 1}"}));
  EXPECT_EQ(store_->GetJobConfigs({1, 99}).status().code(), absl::StatusCode::kNotFound);
  // A failed read leaves the store usable: nothing is left open.
  ASSERT_TRUE(store_->Apply(SweepWithJobs(2, 4, 1)).ok());
  EXPECT_TRUE(*store_->HasResult("k1"));
}

TEST_P(StoreContract, SweepMetricsComeByResultKeyForThatSweepOnly) {
  ASSERT_TRUE(store_->Apply(SweepWithJobs(1, 1, 3)).ok());
  ASSERT_TRUE(store_->Apply(SweepWithJobs(2, 4, 1)).ok());
  Batch b;
  b.results.push_back(ResultRow{"k1", "d1", {{"a", 1.0}, {"b", 2.0}}, "{}", "", 5});
  b.results.push_back(ResultRow{"k3", "d3", {{"a", 3.0}}, "{}", "", 5});
  b.results.push_back(ResultRow{"k4", "d4", {{"a", 4.0}}, "{}", "", 5});  // sweep 2's
  ASSERT_TRUE(store_->Apply(b).ok());
  Reopen();
  auto m = store_->GetSweepMetrics(1, 1, 1000);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->size(), 2u);  // k2 has no result, k4 is another sweep's
  EXPECT_EQ(m->at("k1"), (std::map<std::string, double>{{"a", 1.0}, {"b", 2.0}}));
  EXPECT_EQ(m->at("k3").at("a"), 3.0);
  EXPECT_TRUE(store_->GetSweepMetrics(7, 1, 1000)->empty());
  // A page of the sweep's jobs: ids 2 and 3 only.
  auto page = store_->GetSweepMetrics(1, 2, 3);
  ASSERT_TRUE(page.ok()) << page.status();
  ASSERT_EQ(page->size(), 1u);
  EXPECT_EQ(page->count("k3"), 1u);
  EXPECT_EQ(store_->GetSweepJobConfigs(1, 2, 3)->size(), 2u);
  EXPECT_EQ(store_->GetSweepJobConfigs(1, 1, 1000)->size(), 3u);
}

TEST_P(StoreContract, BatchIsAtomic) {
  ASSERT_TRUE(store_->Apply(SweepWithJobs(1, 1, 1)).ok());
  Batch bad = SweepWithJobs(2, 10, 2);
  bad.sweeps.clear();  // jobs of a sweep that does not exist: foreign key
  bad.results.push_back(ResultRow{"k10", "d", {}, "{}", "", 1});
  EXPECT_FALSE(store_->Apply(bad).ok());
  Reopen();
  EXPECT_EQ(store_->Load()->jobs.size(), 1u);
  // (The memory fake checks only the job foreign key; SQLite rolls back the whole batch.)
  if (GetParam() == "sqlite") {
    EXPECT_FALSE(store_->GetResult("k10")->has_value());
  }
}

INSTANTIATE_TEST_SUITE_P(Stores, StoreContract, ::testing::Values("sqlite", "memory"),
                         [](const auto& param_info) { return param_info.param; });

}  // namespace
}  // namespace tells
