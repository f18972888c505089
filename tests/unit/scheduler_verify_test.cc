// Verification by replication: a job chosen for it is recorded once two runs on
// different workers agree; a worker whose result two others contradict is quarantined.
#include <gtest/gtest.h>

#include <set>

#include "tests/unit/scheduler_fixture.h"

namespace tells {
namespace {

constexpr const char* kOneAlice = "name: one\ngame: nav5x5\nalice:\n  steps: 200\n";

class VerifyTest : public SchedulerTest {
 protected:
  void SetUp() override {
    verify_fraction_ = 1.0;
    Restart();
  }
  // A result that says what it likes, signed anew: what a lying worker sends.
  static v1::Result Lie(v1::Result r) {
    for (auto& m : *r.mutable_metrics()) {
      if (m.name() == "exact_reward") m.set_value(0.5);
    }
    SignResult(&r);
    return r;
  }
  std::vector<std::string> Events() { return scheduler_->TakeVerifyEvents(); }
  std::string DoneDigest() {
    const auto jobs = *scheduler_->Jobs(1, true);
    return jobs.front().row.state == JobState::kDone ? (*memory_->GetResult(jobs.front().row.key))->digest
                                                     : "";
  }
};

TEST_F(VerifyTest, TwoAgreeingRunsOnDifferentWorkersRecordTheResultVerified) {
  const SweepInfo s = *scheduler_->Submit(kOneAlice, "one.yaml", 0, {});
  const std::string a = Worker("a"), b = Worker("b");
  const Lease first = (*scheduler_->TryLease(a, 1))[0];
  EXPECT_TRUE(*scheduler_->Complete(a, first.job_id, first.lease_id, first.key, Run(first)));
  EXPECT_EQ(Count(s.row.id, JobState::kPending), 1);  // not recorded yet: it runs again
  EXPECT_FALSE(memory_->GetResult(first.key)->has_value());
  EXPECT_TRUE(scheduler_->TryLease(a, 1)->empty());  // not on the worker that ran it
  const Lease second = (*scheduler_->TryLease(b, 1))[0];
  EXPECT_EQ(second.job_id, first.job_id);
  EXPECT_TRUE(*scheduler_->Complete(b, second.job_id, second.lease_id, second.key, Run(second)));
  EXPECT_EQ(Count(s.row.id, JobState::kDone), 1);
  const auto jobs = *scheduler_->Jobs(s.row.id, true);
  EXPECT_TRUE(jobs[0].row.verified);
  EXPECT_EQ(DoneDigest(), Run(first).digest());
  const auto events = Events();
  ASSERT_EQ(events.size(), 2u);
  EXPECT_NE(events[1].find("verified: 2 workers' runs agree"), std::string::npos) << events[1];
}

TEST_F(VerifyTest, ALyingWorkerIsOutvotedAndQuarantined) {
  const SweepInfo s = *scheduler_->Submit(kOneAlice, "one.yaml", 0, {});
  const std::string liar = Worker("liar"), a = Worker("a"), b = Worker("b");
  const Lease l1 = (*scheduler_->TryLease(liar, 1))[0];
  const v1::Result truth = Run(l1);
  EXPECT_TRUE(*scheduler_->Complete(liar, l1.job_id, l1.lease_id, l1.key, Lie(truth)));
  const Lease l2 = (*scheduler_->TryLease(a, 1))[0];
  EXPECT_TRUE(*scheduler_->Complete(a, l2.job_id, l2.lease_id, l2.key, Run(l2)));
  EXPECT_EQ(Count(s.row.id, JobState::kPending), 1);  // disputed: a third run decides
  EXPECT_TRUE(scheduler_->TryLease(liar, 1)->empty());
  EXPECT_TRUE(scheduler_->TryLease(a, 1)->empty());
  const Lease l3 = (*scheduler_->TryLease(b, 1))[0];
  EXPECT_TRUE(*scheduler_->Complete(b, l3.job_id, l3.lease_id, l3.key, Run(l3)));
  EXPECT_EQ(Count(s.row.id, JobState::kDone), 1);
  EXPECT_EQ(DoneDigest(), truth.digest());  // the majority's
  const auto workers = *scheduler_->Workers();
  for (const auto& w : workers) {
    EXPECT_EQ(w.state == WorkerState::kQuarantined, w.row.id == liar) << w.row.id;
  }
  // Quarantined: leased nothing, its results not recorded, until an admin clears it; and
  // the quarantine outlives a restart of the coordinator.
  Restart();
  *scheduler_->Submit("name: two\ngame: nav5x5\nalice:\n  steps: 300\n", "two.yaml", 0, {});
  const auto refused = scheduler_->TryLease(liar, 1);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(refused.status().message().find("disagreed with two other workers'"), std::string::npos)
      << refused.status();
  EXPECT_TRUE(scheduler_->ClearQuarantine(liar).ok());
  EXPECT_EQ(scheduler_->TryLease(liar, 1)->size(), 1u);
  EXPECT_EQ(scheduler_->ClearQuarantine(liar).status().code(), absl::StatusCode::kFailedPrecondition);
}

TEST_F(VerifyTest, TheSameWorkerCannotVerifyItsOwnResult) {
  *scheduler_->Submit(kOneAlice, "one.yaml", 0, {});
  const std::string a = Worker("a");
  const Lease first = (*scheduler_->TryLease(a, 1))[0];
  const v1::Result r = Run(first);
  EXPECT_TRUE(*scheduler_->Complete(a, first.job_id, first.lease_id, first.key, r));
  // The same result again, under the lease it answered: not a second vote.
  const auto again = scheduler_->Complete(a, first.job_id, first.lease_id, first.key, r);
  EXPECT_FALSE(again.ok() && *again);
  EXPECT_EQ(Count(1, JobState::kPending), 1);
}

TEST_F(VerifyTest, WhichJobsAreVerifiedIsDrawnFromTheirKeysAndASeed) {
  verify_fraction_ = 0.3;
  Restart();
  const SweepInfo s = *scheduler_->Submit("name: many\ngame: nav5x5\nalice:\n  seeds: 200\n  steps: 100\n",
                                          "many.yaml", 0, {});
  const std::string a = Worker("a");
  Drain(a);  // one worker: the chosen jobs wait for another
  const int64_t waiting = Count(s.row.id, JobState::kPending);
  EXPECT_GT(waiting, 200 * 0.3 - 25);  // a binomial draw: 60 expected, sd 6.5
  EXPECT_LT(waiting, 200 * 0.3 + 25);
  const std::string b = Worker("b");
  Drain(b);
  EXPECT_EQ(Count(s.row.id, JobState::kDone), 200);
  int verified = 0;
  const std::vector<JobInfo> jobs = *scheduler_->Jobs(s.row.id, false);
  for (const auto& j : jobs) verified += j.row.verified ? 1 : 0;
  EXPECT_EQ(verified, waiting);
  // Another seed draws other jobs: a worker that knows the keys cannot tell which.
  auto waiting_after_one_worker = [&](Scheduler& sched) {
    const SweepInfo t =
        *sched.Submit("name: many\ngame: nav5x5\nalice:\n  seeds: 40\n  steps: 100\n", "m", 0, {});
    const std::string w = sched.Register("one", 1)->worker_id;
    for (auto leases = *sched.TryLease(w, 4); !leases.empty(); leases = *sched.TryLease(w, 4)) {
      for (const auto& l : leases) EXPECT_TRUE(sched.Complete(w, l.job_id, l.lease_id, l.key, Run(l)).ok());
    }
    std::set<int64_t> out;
    const std::vector<JobInfo> listed = *sched.Jobs(t.row.id, false);
    for (const auto& j : listed) {
      if (j.row.state == JobState::kPending) out.insert(j.row.id);
    }
    return out;
  };
  std::unique_ptr<Store> store_a = NewMemoryStore(), store_b = NewMemoryStore();
  SchedulerOptions o;
  o.verify_fraction = 0.3;
  o.now_ms = [this] { return now_; };
  o.verify_seed = "seed-a";
  auto a_sched = *Scheduler::Create(store_a.get(), o);
  o.verify_seed = "seed-b";
  auto b_sched = *Scheduler::Create(store_b.get(), o);
  EXPECT_NE(waiting_after_one_worker(*a_sched), waiting_after_one_worker(*b_sched));
}

}  // namespace
}  // namespace tells
