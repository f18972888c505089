// The scheduler without a network: DAG, leases, retries, cancellation, fair share,
// reuse and restart, on the in-memory store with a fake clock.
#include <gtest/gtest.h>

#include "tests/unit/scheduler_fixture.h"

namespace tells {
namespace {

TEST_F(SchedulerTest, BobsWaitForTheirAliceThenTheSweepFinishes) {
  const SweepInfo s = *scheduler_->Submit(kSweep, "tiny.yaml", 0, {});
  EXPECT_EQ(s.total, 6);
  EXPECT_EQ(Count(s.row.id, JobState::kBlocked), 4);
  const std::string w = Worker();
  auto first = *scheduler_->TryLease(w, 10);
  ASSERT_EQ(first.size(), 2u);  // only the Alices are available
  for (const auto& l : first) EXPECT_NE(l.job_json.find("\"alice\""), std::string::npos);
  EXPECT_TRUE(*scheduler_->Complete(w, first[0].job_id, first[0].lease_id, first[0].key, Run(first[0])));
  EXPECT_EQ(Count(s.row.id, JobState::kPending), 2);  // her two Bobs
  auto bob = *scheduler_->TryLease(w, 1);
  ASSERT_EQ(bob.size(), 1u);
  EXPECT_FALSE(bob[0].alice_policy.empty());  // his Alice's, with his lease
  EXPECT_TRUE(*scheduler_->Complete(w, bob[0].job_id, bob[0].lease_id, bob[0].key, Run(bob[0])));
  EXPECT_TRUE(*scheduler_->Complete(w, first[1].job_id, first[1].lease_id, first[1].key, Run(first[1])));
  Drain(w);
  const SweepInfo done = *scheduler_->GetSweep(s.row.id, "");
  EXPECT_EQ(done.state, SweepState::kDone);
  EXPECT_EQ(done.counts.at(JobState::kDone), 6);
  auto jobs = *scheduler_->Jobs(s.row.id, true);
  EXPECT_TRUE(jobs[5].metrics.contains("normalized_length"));
  EXPECT_TRUE(scheduler_->Policy(jobs[0].row.id).ok());
  EXPECT_FALSE(scheduler_->Policy(jobs[5].row.id).ok());
}

TEST_F(SchedulerTest, ExpiredLeaseIsRequeuedWithoutCountingAFailureAndDuplicatesAreDropped) {
  const SweepInfo s =
      *scheduler_->Submit("name: one\ngame: nav5x5\nalice:\n  steps: 200\n", "one.yaml", 0, {});
  const std::string lost = Worker("lost");
  const std::string other = Worker("other");
  auto l1 = (*scheduler_->TryLease(lost, 1))[0];
  now_ += 1500;  // past the lease, no heartbeat
  ASSERT_TRUE(scheduler_->Tick().ok());
  auto jobs = *scheduler_->Jobs(s.row.id, false);
  EXPECT_EQ(jobs[0].row.state, JobState::kPending);
  EXPECT_EQ(jobs[0].row.attempts, 0);
  auto l2 = (*scheduler_->TryLease(other, 1))[0];
  EXPECT_NE(l2.lease_id, l1.lease_id);
  const v1::Result result = Run(l2);
  EXPECT_TRUE(*scheduler_->Complete(other, l2.job_id, l2.lease_id, l2.key, result));
  // The lost worker comes back with the same (deterministic) result: acknowledged, dropped.
  EXPECT_FALSE(*scheduler_->Complete(lost, l1.job_id, l1.lease_id, l1.key, result));
  EXPECT_FALSE(*scheduler_->Complete(other, l2.job_id, l2.lease_id, l2.key, result));
  EXPECT_EQ(Count(s.row.id, JobState::kDone), 1);
}

// A new lease is written behind: with the next batch of results, or by a tick once it
// has waited a second, not by every tick (each would be a transaction of its own).
TEST_F(SchedulerTest, ANewLeaseIsWrittenWithTheNextResultOrByATickASecondLater) {
  *scheduler_->Submit("name: two\ngame: nav5x5\nalice:\n  seeds: 2\n  steps: 200\n", "two.yaml", 0, {});
  const std::string w = Worker();
  const Lease first = (*scheduler_->TryLease(w, 1))[0];
  auto stored = [&](int64_t id) {
    const Snapshot snapshot = *memory_->Load();
    for (const JobRow& r : snapshot.jobs) {
      if (r.id == id) return r.state;
    }
    return JobState::kCancelled;
  };
  EXPECT_EQ(stored(first.job_id), JobState::kPending);
  for (int i = 0; i < 9; ++i) {
    now_ += 100;
    ASSERT_TRUE(scheduler_->Tick().ok());
    EXPECT_EQ(stored(first.job_id), JobState::kPending) << i;
  }
  now_ += 100;  // renewed in memory, so still held 1,000 ms after the lease
  EXPECT_TRUE(scheduler_->Heartbeat(w, {{first.job_id, first.lease_id, 0.5}}).cancel.empty());
  ASSERT_TRUE(scheduler_->Tick().ok());
  EXPECT_EQ(stored(first.job_id), JobState::kLeased);
  // The second job's lease goes in with the first job's result, at once.
  const Lease second = (*scheduler_->TryLease(w, 1))[0];
  EXPECT_EQ(stored(second.job_id), JobState::kPending);
  EXPECT_TRUE(*scheduler_->Complete(w, first.job_id, first.lease_id, first.key, Run(first)));
  EXPECT_EQ(stored(first.job_id), JobState::kDone);
  EXPECT_EQ(stored(second.job_id), JobState::kLeased);
}

// A coordinator that stops writes the leases it holds only in memory, so that its
// database shows them leased (and a restart has nothing to re-attach).
TEST_F(SchedulerTest, FlushWritesTheLeasesNotYetWritten) {
  *scheduler_->Submit("name: two\ngame: nav5x5\nalice:\n  seeds: 2\n  steps: 200\n", "two.yaml", 0, {});
  const std::string w = Worker();
  const std::vector<Lease> leases = *scheduler_->TryLease(w, 2);
  ASSERT_EQ(leases.size(), 2u);
  auto leased_in_store = [&] {
    int n = 0;
    const Snapshot snapshot = *memory_->Load();
    for (const JobRow& r : snapshot.jobs) n += r.state == JobState::kLeased ? 1 : 0;
    return n;
  };
  EXPECT_EQ(leased_in_store(), 0);
  ASSERT_TRUE(scheduler_->Flush().ok());
  EXPECT_EQ(leased_in_store(), 2);
  ASSERT_TRUE(scheduler_->Flush().ok());  // nothing left to write
  EXPECT_EQ(leased_in_store(), 2);
}

TEST_F(SchedulerTest, HeartbeatsRenewLeasesAndCarryProgress) {
  const SweepInfo s =
      *scheduler_->Submit("name: one\ngame: nav5x5\nalice:\n  steps: 200\n", "one.yaml", 0, {});
  const std::string w = Worker();
  auto l = (*scheduler_->TryLease(w, 1))[0];
  for (int i = 0; i < 5; ++i) {
    now_ += 600;
    EXPECT_TRUE(scheduler_->Heartbeat(w, {{l.job_id, l.lease_id, 0.1 * (i + 1)}}).cancel.empty());
    ASSERT_TRUE(scheduler_->Tick().ok());
  }
  EXPECT_EQ(Count(s.row.id, JobState::kLeased), 1);
  EXPECT_NEAR(scheduler_->GetSweep(s.row.id, "")->progress, 0.5, 1e-9);
  EXPECT_TRUE(scheduler_->Heartbeat("nobody-9", {}).reregister);
}

const char* kTwoAlices = "name: two\ngame: nav5x5\nalice:\n  seeds: 2\n  steps: 200\n";

TEST_F(SchedulerTest, ALeaseTheWorkerNeverGotIsRequeuedAfterTwoHeartbeatsWithoutIt) {
  const SweepInfo s = *scheduler_->Submit(kTwoAlices, "two.yaml", 0, {});
  const std::string w = Worker();
  const auto leases = *scheduler_->TryLease(w, 2);
  ASSERT_EQ(leases.size(), 2u);
  const Lease& got = leases[0];
  const Lease& lost = leases[1];  // its reply never reached the worker
  const std::vector<int64_t> none;
  const std::vector<RunningJob> holds = {{got.job_id, got.lease_id, 0.1}};
  // Heartbeats sent right after the lease may not have it yet: they do not count.
  now_ += 50;
  EXPECT_TRUE(scheduler_->Heartbeat(w, holds, &none).requeued.empty());
  EXPECT_TRUE(scheduler_->Heartbeat(w, holds, &none).requeued.empty());
  now_ += 200;  // a heartbeat interval after the lease: the first that counts
  EXPECT_TRUE(scheduler_->Heartbeat(w, holds, &none).requeued.empty());
  now_ += 200;
  const HeartbeatResult hb = scheduler_->Heartbeat(w, holds, &none);
  ASSERT_EQ(hb.requeued.size(), 1u);
  EXPECT_EQ(hb.requeued[0], lost.job_id);
  EXPECT_EQ(Count(s.row.id, JobState::kLeased), 1);
  EXPECT_EQ(Count(s.row.id, JobState::kPending), 1);
  // 450 ms after the lease, long before it would have expired (1 s): leased again.
  const auto again = *scheduler_->TryLease(Worker("other"), 1);
  ASSERT_EQ(again.size(), 1u);
  EXPECT_EQ(again[0].job_id, lost.job_id);
  const auto workers = scheduler_->Workers();
  ASSERT_TRUE(workers.ok());
  for (const WorkerInfo& info : *workers) EXPECT_EQ(info.running, 1) << info.row.id;
}

TEST_F(SchedulerTest, ResultsOnTheirWayAndWorkersThatDoNotListEverythingAreNotSecondGuessed) {
  const SweepInfo s = *scheduler_->Submit(kTwoAlices, "two.yaml", 0, {});
  const std::string w = Worker();
  const auto leases = *scheduler_->TryLease(w, 2);
  ASSERT_EQ(leases.size(), 2u);
  const std::vector<int64_t> delivering = {leases[0].job_id};  // finished, result being sent
  const std::vector<RunningJob> running = {{leases[1].job_id, leases[1].lease_id, 0.5}};
  for (int i = 0; i < 4; ++i) {
    now_ += 120;
    EXPECT_TRUE(scheduler_->Heartbeat(w, running, &delivering).requeued.empty());
  }
  // A worker that does not say it lists every job it holds (an older one) lists none.
  for (int i = 0; i < 4; ++i) {
    now_ += 120;
    EXPECT_TRUE(scheduler_->Heartbeat(w, {}).requeued.empty());
  }
  EXPECT_EQ(Count(s.row.id, JobState::kLeased), 2);
  EXPECT_TRUE(*scheduler_->Complete(w, leases[0].job_id, leases[0].lease_id, leases[0].key, Run(leases[0])));
}

TEST_F(SchedulerTest, AJobRequeuedWhileItsLeaseReplyWasLateIsTakenBackByItsWorker) {
  const SweepInfo s = *scheduler_->Submit(kTwoAlices, "two.yaml", 0, {});
  const std::string w = Worker();
  const auto leases = *scheduler_->TryLease(w, 2);
  ASSERT_EQ(leases.size(), 2u);
  const std::vector<int64_t> none;
  const std::vector<RunningJob> first = {{leases[0].job_id, leases[0].lease_id, 0.1}};
  for (int i = 0; i < 2; ++i) {
    now_ += 250;
    scheduler_->Heartbeat(w, first, &none);
  }
  ASSERT_EQ(Count(s.row.id, JobState::kPending), 1);
  // The reply did arrive after all: the worker's next heartbeat has the job, which is its again.
  const std::vector<RunningJob> both = {first[0], {leases[1].job_id, leases[1].lease_id, 0.0}};
  EXPECT_TRUE(scheduler_->Heartbeat(w, both, &none).cancel.empty());
  EXPECT_EQ(Count(s.row.id, JobState::kLeased), 2);
  EXPECT_TRUE(*scheduler_->Complete(w, leases[1].job_id, leases[1].lease_id, leases[1].key, Run(leases[1])));
}

TEST_F(SchedulerTest, FailuresAreRetriedThenFailTheAliceAndHerBobs) {
  const SweepInfo s = *scheduler_->Submit(kSweep, "tiny.yaml", 0, {});
  const std::string w = Worker();
  auto l = (*scheduler_->TryLease(w, 1))[0];
  EXPECT_TRUE(*scheduler_->Fail(w, l.job_id, l.lease_id, "boom", false));
  // A report on a lease that is over (a retry of the call, another worker's, a made-up
  // one) changes nothing and says so.
  EXPECT_FALSE(*scheduler_->Fail(w, l.job_id, l.lease_id, "boom", false));
  EXPECT_FALSE(*scheduler_->Fail("", l.job_id, 0, "", false));
  auto again = (*scheduler_->TryLease(w, 1))[0];
  EXPECT_EQ(again.job_id, l.job_id);
  EXPECT_FALSE(*scheduler_->Fail(Worker(), again.job_id, again.lease_id, "not mine", false));
  // Handing back is not a failure.
  EXPECT_TRUE(*scheduler_->Fail(w, again.job_id, again.lease_id, "stopping", true));
  auto third = (*scheduler_->TryLease(w, 1))[0];
  EXPECT_EQ((*scheduler_->Jobs(s.row.id, false))[0].row.attempts, 1);
  ASSERT_TRUE(scheduler_->Fail(w, third.job_id, third.lease_id, "boom again", false).ok());
  auto jobs = *scheduler_->Jobs(s.row.id, false);
  EXPECT_EQ(jobs[0].row.state, JobState::kFailed);
  EXPECT_EQ(jobs[0].row.error, "boom again");
  EXPECT_EQ(jobs[2].row.state, JobState::kFailed);  // her Bobs
  EXPECT_EQ(jobs[2].row.error, "alice job 1 failed");
  Drain(w);
  EXPECT_EQ(scheduler_->GetSweep(s.row.id, "")->state, SweepState::kFailed);
}

TEST_F(SchedulerTest, CancelReachesRunningJobs) {
  const SweepInfo s = *scheduler_->Submit(kSweep, "tiny.yaml", 0, {});
  const std::string w = Worker();
  auto l = (*scheduler_->TryLease(w, 1))[0];
  EXPECT_EQ(*scheduler_->Cancel(s.row.id), 6);
  const auto hb = scheduler_->Heartbeat(w, {{l.job_id, l.lease_id, 0.3}});
  ASSERT_EQ(hb.cancel.size(), 1u);
  EXPECT_EQ(hb.cancel[0], l.job_id);
  EXPECT_TRUE(scheduler_->TryLease(w, 10)->empty());
  EXPECT_FALSE(*scheduler_->Complete(w, l.job_id, l.lease_id, l.key, Run(l)));
  EXPECT_EQ(scheduler_->GetSweep(s.row.id, "")->state, SweepState::kCancelled);
}

TEST_F(SchedulerTest, ResubmittingAFinishedSweepReusesEveryResult) {
  const SweepInfo s = *scheduler_->Submit(kSweep, "tiny.yaml", 0, {});
  EXPECT_EQ(Drain(Worker()), 6);
  const SweepInfo again = *scheduler_->Submit(kSweep, "tiny.yaml", 0, {});
  EXPECT_EQ(again.reused, 6);
  EXPECT_EQ(again.state, SweepState::kDone);
  EXPECT_TRUE(scheduler_->TryLease(Worker(), 10)->empty());
  EXPECT_EQ(scheduler_->GetSweep(0, "tiny")->row.id, again.row.id);  // by name: the latest
  (void)s;
}

TEST_F(SchedulerTest, PriorityFirstThenFairShare) {
  const SweepInfo a =
      *scheduler_->Submit("name: a\ngame: nav5x5\nalice:\n  seeds: 4\n  steps: 100\n", "a", 0, {});
  const SweepInfo b =
      *scheduler_->Submit("name: b\ngame: nav5x5\nalice:\n  seeds: 4\n  steps: 101\n", "b", 0, {});
  const SweepInfo c =
      *scheduler_->Submit("name: c\ngame: nav5x5\nalice:\n  seeds: 2\n  steps: 102\n", "c", 5, {});
  auto leases = *scheduler_->TryLease(Worker(), 6);
  ASSERT_EQ(leases.size(), 6u);
  std::map<int64_t, int> per_sweep;
  for (const auto& l : leases) {
    for (const SweepInfo* s : {&a, &b, &c}) {
      const auto jobs = *scheduler_->Jobs(s->row.id, false);
      for (const auto& j : jobs) {
        if (j.row.id == l.job_id) per_sweep[s->row.id]++;
      }
    }
  }
  EXPECT_EQ(per_sweep[c.row.id], 2);  // the high-priority sweep first, all of it
  EXPECT_EQ(per_sweep[a.row.id], 2);  // then a and b share
  EXPECT_EQ(per_sweep[b.row.id], 2);
}

TEST_F(SchedulerTest, TheLastJobsAreSharedOutByWorkerSlots) {
  scheduler_->Submit("name: a\ngame: nav5x5\nalice:\n  seeds: 14\n  steps: 100\n", "a", 0, {}).IgnoreError();
  const std::string one = Worker("one");
  const std::string two = scheduler_->Register("two", 3)->worker_id;
  auto first = *scheduler_->TryLease(one, 64);
  EXPECT_EQ(first.size(), 4u);                            // 14 left, its 1 slot of 4 (rounded up)
  EXPECT_TRUE(scheduler_->TryLease(one, 64)->empty());    // it holds its share already
  EXPECT_EQ(scheduler_->TryLease(two, 64)->size(), 10u);  // the rest: 3 slots of 4 would be 11
  for (const auto& l : first) ASSERT_TRUE(*scheduler_->Complete(one, l.job_id, l.lease_id, l.key, Run(l)));
  scheduler_->Submit("name: c\ngame: nav5x5\nalice:\n  seeds: 2\n  steps: 101\n", "c", 0, {}).IgnoreError();
  EXPECT_EQ(scheduler_->TryLease(one, 64)->size(), 2u);  // 12 left: its share is 3, only 2 pending
  EXPECT_TRUE(scheduler_->TryLease(two, 64)->empty());
  // A worker not seen for a lease period has no share: the one left may take everything.
  scheduler_->Submit("name: b\ngame: nav5x5\nalice:\n  seeds: 6\n  steps: 102\n", "b", 0, {}).IgnoreError();
  now_ += 1500;
  EXPECT_EQ(scheduler_->TryLease(one, 64)->size(), 6u);
}

TEST_F(SchedulerTest, AStoppingWorkerIsLeasedNothingAndHasNoShare) {
  scheduler_->Submit("name: a\ngame: nav5x5\nalice:\n  seeds: 4\n  steps: 100\n", "a", 0, {}).IgnoreError();
  const std::string leaving = Worker("leaving");
  const std::string staying = Worker("staying");
  EXPECT_TRUE(scheduler_->Leaving(leaving));
  EXPECT_FALSE(scheduler_->Leaving(leaving));  // once: saying it again changes nothing
  const auto refused = scheduler_->TryLease(leaving, 4);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(refused.status().message().find("stopping"), std::string::npos) << refused.status();
  EXPECT_EQ(scheduler_->TryLease(staying, 64)->size(), 4u);  // the only live worker: all of it
  EXPECT_FALSE(scheduler_->Leaving("nobody"));               // unknown workers are ignored
}

// The store is asked to fold its journal into the database when the last waiting job is
// leased (at most once a second) and when nothing is left to run, not on other leases.
TEST_F(SchedulerTest, TheStoreIsAskedToCheckpointWhenTheLastJobsAreOutAndWhenAllIsDone) {
  const SweepInfo s = *scheduler_->Submit(kSweep, "tiny.yaml", 0, {});  // 2 Alices, 2 Bobs each
  const std::string w = Worker();
  auto a1 = *scheduler_->TryLease(w, 1);
  ASSERT_EQ(a1.size(), 1u);
  EXPECT_EQ(flaky_.checkpoints_asked, 0);  // an Alice still waits
  auto a2 = *scheduler_->TryLease(w, 1);
  ASSERT_EQ(a2.size(), 1u);
  EXPECT_EQ(flaky_.checkpoints_asked, 1);  // nothing waits now
  EXPECT_TRUE(scheduler_->TryLease(w, 1)->empty());
  EXPECT_EQ(flaky_.checkpoints_asked, 1);  // a lease of nothing asks nothing
  now_ += 100;
  EXPECT_TRUE(*scheduler_->Complete(w, a1[0].job_id, a1[0].lease_id, a1[0].key, Run(a1[0])));
  auto bobs = *scheduler_->TryLease(w, 2);  // her two Bobs: nothing waits again, but too soon
  ASSERT_EQ(bobs.size(), 2u);
  EXPECT_EQ(flaky_.checkpoints_asked, 1);
  now_ += 1000;
  EXPECT_TRUE(*scheduler_->Complete(w, a2[0].job_id, a2[0].lease_id, a2[0].key, Run(a2[0])));
  auto b1 = *scheduler_->TryLease(w, 1);
  ASSERT_EQ(b1.size(), 1u);
  EXPECT_EQ(flaky_.checkpoints_asked, 1);  // one of her Bobs still waits
  auto b2 = *scheduler_->TryLease(w, 1);
  ASSERT_EQ(b2.size(), 1u);
  EXPECT_EQ(flaky_.checkpoints_asked, 2);  // a second later, the last one is out
  for (const auto* l : {&bobs[0], &bobs[1], &b1[0]}) {
    EXPECT_TRUE(*scheduler_->Complete(w, l->job_id, l->lease_id, l->key, Run(*l)));
  }
  EXPECT_EQ(flaky_.checkpoints_asked, 2);  // one is still running
  EXPECT_TRUE(*scheduler_->Complete(w, b2[0].job_id, b2[0].lease_id, b2[0].key, Run(b2[0])));
  EXPECT_EQ(flaky_.checkpoints_asked, 3);  // all done
  EXPECT_EQ(scheduler_->GetSweep(s.row.id, "")->state, SweepState::kDone);
}

TEST_F(SchedulerTest, LeasedJobsCountsWhatIsOut) {
  // The completion writer gathers a group only until every job still out is in it.
  scheduler_->Submit("name: a\ngame: nav5x5\nalice:\n  seeds: 3\n  steps: 100\n", "a", 0, {}).IgnoreError();
  const std::string w = Worker();
  EXPECT_EQ(scheduler_->LeasedJobs(), 0u);
  const auto leases = *scheduler_->TryLease(w, 2);
  ASSERT_EQ(leases.size(), 2u);
  EXPECT_EQ(scheduler_->LeasedJobs(), 2u);
  const Lease& l = leases[0];
  EXPECT_TRUE(*scheduler_->Complete(w, l.job_id, l.lease_id, l.key, Run(l)));
  EXPECT_EQ(scheduler_->LeasedJobs(), 1u);
}

TEST_F(SchedulerTest, JobsComeInPagesInIdOrder) {
  const SweepInfo s =
      *scheduler_->Submit("name: a\ngame: nav5x5\nalice:\n  seeds: 5\n  steps: 100\n", "a", 0, {});
  const std::string w = Worker();
  const auto leases = *scheduler_->TryLease(w, 1);
  ASSERT_EQ(leases.size(), 1u);
  EXPECT_TRUE(*scheduler_->Complete(w, leases[0].job_id, leases[0].lease_id, leases[0].key, Run(leases[0])));
  bool more = false;
  const auto first = *scheduler_->Jobs(s.row.id, true, 0, 2, &more);
  ASSERT_EQ(first.size(), 2u);
  EXPECT_TRUE(more);
  EXPECT_LT(first[0].row.id, first[1].row.id);
  EXPECT_FALSE(first[0].row.config_json.empty());  // documents come with the page
  const auto second = *scheduler_->Jobs(s.row.id, true, first[1].row.id, 2, &more);
  ASSERT_EQ(second.size(), 2u);
  EXPECT_TRUE(more);
  EXPECT_GT(second[0].row.id, first[1].row.id);
  const auto last = *scheduler_->Jobs(s.row.id, true, second[1].row.id, 2, &more);
  ASSERT_EQ(last.size(), 1u);
  EXPECT_FALSE(more);
  const auto none = *scheduler_->Jobs(s.row.id, true, last[0].row.id, 2, &more);
  EXPECT_TRUE(none.empty());
  EXPECT_FALSE(more);
  // The finished job's metrics are on whichever page holds it.
  size_t with_metrics = 0;
  for (const auto* page : {&first, &second, &last}) {
    for (const auto& j : *page) with_metrics += j.metrics.empty() ? 0 : 1;
  }
  EXPECT_EQ(with_metrics, 1u);
  EXPECT_EQ(scheduler_->Jobs(s.row.id, false)->size(), 5u);  // unpaged: all of them
}

TEST_F(SchedulerTest, RestartKeepsLeasesForOneLeasePeriod) {
  const SweepInfo s = *scheduler_->Submit(kSweep, "tiny.yaml", 0, {});
  const std::string w = Worker();
  auto leases = *scheduler_->TryLease(w, 2);
  ASSERT_TRUE(*scheduler_->Complete(w, leases[0].job_id, leases[0].lease_id, leases[0].key, Run(leases[0])));
  Restart();  // the coordinator dies and comes back on the same store
  EXPECT_EQ(Count(s.row.id, JobState::kLeased), 1);
  EXPECT_EQ(Count(s.row.id, JobState::kPending), 2);
  // The worker re-attaches by heartbeating and completes its job.
  EXPECT_TRUE(scheduler_->Heartbeat(w, {{leases[1].job_id, leases[1].lease_id, 0.5}}).cancel.empty());
  EXPECT_TRUE(*scheduler_->Complete(w, leases[1].job_id, leases[1].lease_id, leases[1].key, Run(leases[1])));
  // New ids continue after the old ones.
  const SweepInfo t = *scheduler_->Submit("name: t\ngame: nav5x5\nalice:\n  steps: 50\n", "t", 0, {});
  EXPECT_GT(t.row.id, s.row.id);
  EXPECT_NE(Worker(), w);
  Drain(w);
  EXPECT_EQ(scheduler_->GetSweep(s.row.id, "")->state, SweepState::kDone);
}

// A heartbeat can arrive after the worker gave the same lease back (a stopping worker's
// last heartbeat, built while it handed its queued jobs back): it must not take the job
// again, which would leave it leased to a worker that is gone until the lease expires.
// A lease that merely expired is still re-attached.
TEST_F(SchedulerTest, AHeartbeatAfterAHandBackOrAFailureDoesNotTakeTheJobAgain) {
  const SweepInfo s = *scheduler_->Submit(kTwoAlices, "two.yaml", 0, {});
  const std::string w = scheduler_->Register("leaving", 2)->worker_id;
  auto leases = *scheduler_->TryLease(w, 2);
  ASSERT_EQ(leases.size(), 2u);
  EXPECT_TRUE(scheduler_->Leaving(w));  // as the Fail call of a hand-back does
  ASSERT_TRUE(scheduler_->Fail(w, leases[0].job_id, leases[0].lease_id, "worker stopping", true).ok());
  ASSERT_TRUE(scheduler_->Fail(w, leases[1].job_id, leases[1].lease_id, "boom", false).ok());
  const auto hb = scheduler_->Heartbeat(
      w, {{leases[0].job_id, leases[0].lease_id, 0.0}, {leases[1].job_id, leases[1].lease_id, 0.5}});
  EXPECT_EQ(hb.cancel, (std::vector<int64_t>{leases[0].job_id, leases[1].job_id}));
  EXPECT_EQ(Count(s.row.id, JobState::kPending), 2);
  EXPECT_EQ(Count(s.row.id, JobState::kLeased), 0);
  const std::string other = scheduler_->Register("other", 2)->worker_id;
  auto again = *scheduler_->TryLease(other, 2);
  ASSERT_EQ(again.size(), 2u);
  // Expired (the worker was away): its heartbeat takes the job back.
  now_ += 1500;
  ASSERT_TRUE(scheduler_->Tick().ok());
  EXPECT_EQ(Count(s.row.id, JobState::kPending), 2);
  EXPECT_TRUE(scheduler_->Heartbeat(other, {{again[0].job_id, again[0].lease_id, 0.5}}).cancel.empty());
  EXPECT_EQ(Count(s.row.id, JobState::kLeased), 1);
}

}  // namespace
}  // namespace tells
