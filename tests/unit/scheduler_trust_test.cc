// The scheduler against callers that lie: results for leases they were not given, workers
// that speak for others.
#include <gtest/gtest.h>

#include "tests/unit/scheduler_fixture.h"

namespace tells {
namespace {

constexpr const char* kOneAlice = "name: one\ngame: nav5x5\nalice:\n  steps: 200\n";

TEST_F(SchedulerTest, LeaseIdsAreRandomAndNewOnEveryLease) {
  *scheduler_->Submit("name: two\ngame: nav5x5\nalice:\n  seeds: 2\n  steps: 200\n", "t", 0, {});
  const std::string w = Worker();
  const auto leases = *scheduler_->TryLease(w, 2);
  ASSERT_EQ(leases.size(), 2u);
  // Not consecutive: one lease says nothing of the next (a counter would).
  EXPECT_GT(std::abs(leases[1].lease_id - leases[0].lease_id), 1 << 20);
  now_ += 1500;  // expired
  ASSERT_TRUE(scheduler_->Tick().ok());
  const auto again = *scheduler_->TryLease(w, 2);
  ASSERT_EQ(again.size(), 2u);
  EXPECT_NE(again[0].lease_id, leases[0].lease_id);
  EXPECT_NE(again[1].lease_id, leases[1].lease_id);
}

TEST_F(SchedulerTest, AResultIsAcceptedOnlyForALeaseTheJobWasGivenAndFromItsHolder) {
  const SweepInfo s = *scheduler_->Submit(kOneAlice, "one.yaml", 0, {});
  const std::string holder = Worker("holder");
  const std::string other = Worker("other");
  const Lease l = (*scheduler_->TryLease(holder, 1))[0];
  const v1::Result r = Run(l);
  // An invented lease id, and the right one from a worker that does not hold it.
  for (const auto& [worker, lease] : {std::pair{holder, int64_t{424242}}, std::pair{other, l.lease_id}}) {
    const auto refused = scheduler_->Complete(worker, l.job_id, lease, l.key, r);
    EXPECT_EQ(refused.status().code(), absl::StatusCode::kFailedPrecondition) << refused.status();
    EXPECT_NE(refused.status().message().find("is not one it was given"), std::string::npos);
  }
  EXPECT_EQ(Count(s.row.id, JobState::kLeased), 1);
  EXPECT_TRUE(*scheduler_->Complete(holder, l.job_id, l.lease_id, l.key, r));
  EXPECT_EQ(Count(s.row.id, JobState::kDone), 1);
}

TEST_F(SchedulerTest, ALateResultOfAnExpiredLeaseIsAcceptedFromTheWorkerThatHeldIt) {
  const SweepInfo s = *scheduler_->Submit(kOneAlice, "one.yaml", 0, {});
  const std::string slow = Worker("slow");
  const std::string fast = Worker("fast");
  const Lease first = (*scheduler_->TryLease(slow, 1))[0];
  now_ += 1500;  // the slow worker's lease expires and the job goes to the fast one
  ASSERT_TRUE(scheduler_->Tick().ok());
  const Lease second = (*scheduler_->TryLease(fast, 1))[0];
  ASSERT_NE(first.lease_id, second.lease_id);
  const v1::Result r = Run(first);
  // The fast worker cannot answer with the slow one's lease, nor the slow with the fast's.
  EXPECT_FALSE(scheduler_->Complete(fast, first.job_id, first.lease_id, first.key, r).ok());
  EXPECT_FALSE(scheduler_->Complete(slow, first.job_id, second.lease_id, first.key, r).ok());
  EXPECT_TRUE(*scheduler_->Complete(slow, first.job_id, first.lease_id, first.key, r));
  EXPECT_EQ(Count(s.row.id, JobState::kDone), 1);
  EXPECT_FALSE(*scheduler_->Complete(fast, second.job_id, second.lease_id, second.key, r));  // first wins
}

TEST_F(SchedulerTest, AHeartbeatReattachesOnlyALeaseThatWorkerWasGiven) {
  const SweepInfo s = *scheduler_->Submit(kOneAlice, "one.yaml", 0, {});
  const std::string holder = Worker("holder");
  const std::string other = Worker("other");
  const Lease l = (*scheduler_->TryLease(holder, 1))[0];
  now_ += 1500;
  ASSERT_TRUE(scheduler_->Tick().ok());
  ASSERT_EQ(Count(s.row.id, JobState::kPending), 1);
  // Another worker naming the lease, or the holder naming one it never had, is told to stop.
  EXPECT_EQ(scheduler_->Heartbeat(other, {{l.job_id, l.lease_id, 0.5}}).cancel,
            std::vector<int64_t>{l.job_id});
  EXPECT_EQ(scheduler_->Heartbeat(holder, {{l.job_id, 7, 0.5}}).cancel, std::vector<int64_t>{l.job_id});
  EXPECT_EQ(Count(s.row.id, JobState::kPending), 1);
  EXPECT_TRUE(scheduler_->Heartbeat(holder, {{l.job_id, l.lease_id, 0.5}}).cancel.empty());
  EXPECT_EQ(Count(s.row.id, JobState::kLeased), 1);
}

TEST_F(SchedulerTest, AWorkerIsKnownByTheSecretItsRegistrationWasGiven) {
  const Registration r = *scheduler_->Register("w", 1);
  EXPECT_EQ(r.secret.size(), 32u);
  EXPECT_TRUE(scheduler_->CheckWorker(r.worker_id, r.secret).ok());
  EXPECT_EQ(scheduler_->CheckWorker(r.worker_id, "").code(), absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(scheduler_->CheckWorker(r.worker_id, std::string(32, '0')).code(),
            absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(scheduler_->CheckWorker("nobody-9", r.secret).code(), absl::StatusCode::kNotFound);
  const Registration other = *scheduler_->Register("w", 1);
  EXPECT_NE(other.secret, r.secret);
  EXPECT_EQ(scheduler_->CheckWorker(other.worker_id, r.secret).code(), absl::StatusCode::kUnauthenticated);
  // The secret outlives a restart of the coordinator (its hash is stored).
  Restart();
  EXPECT_TRUE(scheduler_->CheckWorker(r.worker_id, r.secret).ok());
}

TEST_F(SchedulerTest, ARestartedWorkerTakesUpItsRegistrationWithItsSecretOnly) {
  *scheduler_->Submit(kOneAlice, "one.yaml", 0, {});
  const Registration first = *scheduler_->Register("w", 1);
  const Lease l = (*scheduler_->TryLease(first.worker_id, 1))[0];
  // A wrong secret gets a new registration, not the old one.
  const Registration stranger = *scheduler_->Register("w", 1, first.worker_id, "guess");
  EXPECT_FALSE(stranger.resumed);
  EXPECT_NE(stranger.worker_id, first.worker_id);
  const Registration again = *scheduler_->Register("w", 2, first.worker_id, first.secret);
  EXPECT_TRUE(again.resumed);
  EXPECT_EQ(again.worker_id, first.worker_id);
  EXPECT_NE(again.secret, first.secret);  // the old secret is spent
  EXPECT_EQ(scheduler_->CheckWorker(first.worker_id, first.secret).code(),
            absl::StatusCode::kUnauthenticated);
  EXPECT_TRUE(scheduler_->CheckWorker(again.worker_id, again.secret).ok());
  // Its result from before the restart answers its lease.
  EXPECT_TRUE(*scheduler_->Complete(again.worker_id, l.job_id, l.lease_id, l.key, Run(l)));
}

constexpr const char* kTwoDocuments =
    "name: first\ngame: nav5x5\nalice:\n  steps: 200\n---\nname: second\ngame: nav5x5\nalice:\n  steps: "
    "300\n";

TEST_F(SchedulerTest, TheSweepsOfAFileAreStoredAllOrNone) {
  Submission in{kTwoDocuments, "two.yaml", 0, {}, "alice", "", absl::InfiniteFuture()};
  const Submitted both = *scheduler_->Submit(in);
  ASSERT_EQ(both.sweeps.size(), 2u);
  EXPECT_EQ(both.sweeps[0].row.name, "first");
  EXPECT_EQ(both.sweeps[1].row.name, "second");
  EXPECT_EQ(both.sweeps[1].row.owner, "alice");
  // A bad second document: nothing of the file is stored, and the error has its line.
  in.yaml = std::string(kTwoDocuments) + "---\nname: third\ngame: nav5x5\nalice:\n  beta: .nan\n";
  const auto refused = scheduler_->Submit(in);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("two.yaml:14:9: alice.beta"), std::string::npos)
      << refused.status();
  EXPECT_EQ(scheduler_->List().size(), 2u);
  Restart();
  EXPECT_EQ(scheduler_->List().size(), 2u);
}

TEST_F(SchedulerTest, ASubmitRetriedWithItsRequestIdReturnsTheFirstSweeps) {
  Submission in{kTwoDocuments, "two.yaml", 0, {}, "alice", "req-1", absl::InfiniteFuture()};
  const Submitted first = *scheduler_->Submit(in);
  EXPECT_FALSE(first.retry);
  const Submitted again = *scheduler_->Submit(in);
  EXPECT_TRUE(again.retry);
  ASSERT_EQ(again.sweeps.size(), 2u);
  EXPECT_EQ(again.sweeps[0].row.id, first.sweeps[0].row.id);
  EXPECT_EQ(again.sweeps[1].row.id, first.sweeps[1].row.id);
  EXPECT_EQ(scheduler_->List().size(), 2u);
  Restart();  // the request ids are stored with the sweeps
  EXPECT_TRUE(scheduler_->Submit(in)->retry);
  // Another owner's request id is its own: no probing for what others submitted.
  in.owner = "bob";
  EXPECT_FALSE(scheduler_->Submit(in)->retry);
  EXPECT_EQ(scheduler_->List().size(), 4u);
}

TEST_F(SchedulerTest, ASubmitPastItsDeadlineStoresNothing) {
  Submission in{"name: big\ngame: nav5x5\nalice:\n  seeds: 2000\n",
                "big.yaml",
                0,
                {},
                "",
                "",
                absl::Now() - absl::Seconds(1)};
  const auto late = scheduler_->Submit(in);
  EXPECT_EQ(late.status().code(), absl::StatusCode::kDeadlineExceeded) << late.status();
  EXPECT_NE(late.status().message().find("nothing was stored"), std::string::npos);
  EXPECT_TRUE(scheduler_->List().empty());
  in.deadline = absl::Now() + absl::Seconds(60);
  EXPECT_TRUE(scheduler_->Submit(in).ok());
}

// A write that finds the database damaged stops leasing at once: a job run now could not
// be recorded (before, every completion was refused and the job leased again for ever).
// The refusals are UNAVAILABLE, which a worker keeps its results through.
TEST_F(SchedulerTest, ADamagedDatabaseStopsLeasingAndRefusesWritesAsUnavailable) {
  int damaged_calls = 0;
  scheduler_->SetOnDamaged([&](const absl::Status&) { ++damaged_calls; });
  const SweepInfo s = *scheduler_->Submit(kOneAlice + std::string("  seeds: 2\n"), "two.yaml", 0, {});
  const std::string w = Worker();
  const Lease l = (*scheduler_->TryLease(w, 1))[0];
  flaky_.failure = absl::DataLossError("sqlite: write: database disk image is malformed");
  flaky_.fail_next = 1;
  const auto completed = scheduler_->Complete(w, l.job_id, l.lease_id, l.key, Run(l));
  EXPECT_EQ(completed.status().code(), absl::StatusCode::kUnavailable) << completed.status();
  EXPECT_NE(completed.status().message().find(
                "database is damaged (sqlite: write: database disk image is malformed)"),
            std::string::npos);
  EXPECT_EQ(damaged_calls, 1);
  const auto leased = scheduler_->TryLease(w, 1);  // the other job stays pending
  EXPECT_EQ(leased.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(Count(s.row.id, JobState::kPending), 1);
  EXPECT_EQ(Count(s.row.id, JobState::kDone), 0);
  EXPECT_EQ(damaged_calls, 1);  // told once
}

}  // namespace
}  // namespace tells
