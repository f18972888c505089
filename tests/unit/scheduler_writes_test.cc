// The scheduler's writes and its workers: failed writes, bad and grouped completions,
// forgetting workers and the limit on registrations.
#include <gtest/gtest.h>

#include "tests/unit/scheduler_fixture.h"

namespace tells {
namespace {

TEST_F(SchedulerTest, AFailedWriteChangesNothingAndTheRetrySucceeds) {
  const SweepInfo s =
      *scheduler_->Submit("name: one\ngame: nav5x5\nalice:\n  steps: 200\n", "one.yaml", 0, {});
  const std::string w = Worker();
  auto l = (*scheduler_->TryLease(w, 1))[0];
  const v1::Result result = Run(l);
  flaky_.fail_next = 1;
  auto r = scheduler_->Complete(w, l.job_id, l.lease_id, l.key, result);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(Count(s.row.id, JobState::kLeased), 1);
  EXPECT_TRUE(*scheduler_->Complete(w, l.job_id, l.lease_id, l.key, result));
  EXPECT_EQ(Count(s.row.id, JobState::kDone), 1);
  flaky_.fail_next = 1;
  EXPECT_FALSE(scheduler_->Submit(kSweep, "tiny.yaml", 0, {}).ok());
  EXPECT_EQ(scheduler_->List().size(), 1u);
}

TEST_F(SchedulerTest, BadCompletionsAreRefused) {
  const SweepInfo s =
      *scheduler_->Submit("name: two\ngame: nav5x5\nalice:\n  seeds: 2\n  steps: 200\n", "t", 0, {});
  const std::string w = Worker();
  auto leases = *scheduler_->TryLease(w, 2);
  const v1::Result r0 = Run(leases[0]);
  EXPECT_EQ(scheduler_->Complete(w, leases[1].job_id, leases[1].lease_id, leases[0].key, r0).status().code(),
            absl::StatusCode::kInvalidArgument);  // another job's key
  v1::Result tampered = r0;
  tampered.mutable_metrics(0)->set_value(tampered.metrics(0).value() + 1);
  EXPECT_EQ(
      scheduler_->Complete(w, leases[0].job_id, leases[0].lease_id, leases[0].key, tampered).status().code(),
      absl::StatusCode::kDataLoss);
  v1::Result policy_less = r0;  // an Alice's result without her policy
  policy_less.clear_policy();
  SignResult(&policy_less);
  EXPECT_EQ(scheduler_->Complete(w, leases[0].job_id, leases[0].lease_id, leases[0].key, policy_less)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Count(s.row.id, JobState::kDone), 0);
}

TEST_F(SchedulerTest, AGroupOfCompletionsIsOneWriteWithAnOutcomeEach) {
  const SweepInfo s =
      *scheduler_->Submit("name: three\ngame: nav5x5\nalice:\n  seeds: 3\n  steps: 200\n", "t", 0, {});
  const std::string w = Worker();
  auto leases = *scheduler_->TryLease(w, 3);
  ASSERT_EQ(leases.size(), 3u);
  auto read = [&](const Lease& l, const v1::Result& doc) {
    auto c = Scheduler::ReadCompletion(w, l.job_id, l.lease_id, l.key, doc);
    EXPECT_TRUE(c.ok()) << c.status();
    return *c;
  };
  std::vector<v1::Result> docs;
  for (const auto& l : leases) docs.push_back(Run(l));

  // A failed write fails the whole group and changes nothing.
  flaky_.fail_next = 1;
  std::vector<Completion> group;
  for (size_t i = 0; i < 3; ++i) group.push_back(read(leases[i], docs[i]));
  auto failed = scheduler_->CompleteGroup(group);
  ASSERT_EQ(failed.size(), 3u);
  for (const auto& r : failed) EXPECT_EQ(r.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(Count(s.row.id, JobState::kLeased), 3);

  // Retried with a duplicate inside the group and a job that does not exist: the first
  // completion of each job wins, the duplicate is dropped, the unknown job is NotFound.
  Completion unknown = read(leases[0], docs[0]);
  unknown.job_id = 999;
  group.push_back(read(leases[1], docs[1]));
  group.push_back(unknown);
  auto outcomes = scheduler_->CompleteGroup(group);
  ASSERT_EQ(outcomes.size(), 5u);
  EXPECT_TRUE(*outcomes[0]);
  EXPECT_TRUE(*outcomes[1]);
  EXPECT_TRUE(*outcomes[2]);
  EXPECT_FALSE(*outcomes[3]);
  EXPECT_EQ(outcomes[4].status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(Count(s.row.id, JobState::kDone), 3);
  EXPECT_EQ(scheduler_->GetSweep(s.row.id, "")->state, SweepState::kDone);
  // Every result is stored once, and the worker is credited once per job.
  const auto workers = *scheduler_->Workers();
  ASSERT_EQ(workers.size(), 1u);
  EXPECT_EQ(workers[0].row.completed, 3);
  for (const auto& l : leases) EXPECT_TRUE(*memory_->HasResult(l.key));
}

// A fleet whose workers come and go (a Kubernetes Deployment rolling, Slurm array tasks)
// registers a new worker each time: those gone or lost for long that hold nothing are
// forgotten, so that they are neither listed nor walked nor loaded again; their rows stay.
TEST_F(SchedulerTest, WorkersGoneOrLostForLongAndHoldingNothingAreForgottenButKept) {
  *scheduler_->Submit("name: one\ngame: nav5x5\nalice:\n  steps: 200\n", "one.yaml", 0, {});
  const std::string busy = Worker("busy");
  const std::string idle = Worker("idle");
  const std::string gone = Worker("gone");
  ASSERT_EQ(scheduler_->TryLease(busy, 1)->size(), 1u);
  EXPECT_TRUE(scheduler_->Leaving(gone));
  auto states = [&](bool all) {
    std::vector<std::string> out;
    const auto workers = scheduler_->Workers(all);
    EXPECT_TRUE(workers.ok()) << workers.status();
    if (workers.ok()) {
      static const char* const kNames[] = {"alive", "lost", "gone", "forgotten"};
      for (const auto& w : *workers) out.push_back(w.row.id + " " + kNames[static_cast<int>(w.state)]);
    }
    return out;
  };
  EXPECT_EQ(states(false), (std::vector<std::string>{"busy-1 alive", "gone-3 gone", "idle-2 alive"}));
  now_ += forget_ms_ - 1;
  EXPECT_TRUE(scheduler_->ForgetWorkers()->empty());
  now_ += 1;
  // busy's lease has expired, but until a tick requeues its job it still holds it.
  const auto forgotten = *scheduler_->ForgetWorkers();
  ASSERT_EQ(forgotten.size(), 2u);
  EXPECT_EQ(forgotten[0].id, "gone-3");
  EXPECT_EQ(forgotten[0].forgotten_ms, now_);
  EXPECT_EQ(states(false), (std::vector<std::string>{"busy-1 lost"}));
  EXPECT_EQ(states(true),  // in registration order; the same millisecond's by id
            (std::vector<std::string>{"busy-1 lost", "gone-3 forgotten", "idle-2 forgotten"}));
  ASSERT_TRUE(scheduler_->Tick().ok());
  EXPECT_EQ(scheduler_->ForgetWorkers()->size(), 1u);
  EXPECT_TRUE(states(false).empty());
  // A forgotten worker that comes back is told to register again, and gets a new number,
  // also after a restart, which loads none of them.
  EXPECT_EQ(scheduler_->TryLease(idle, 1).status().code(), absl::StatusCode::kNotFound);
  Restart();
  EXPECT_TRUE(states(false).empty());
  EXPECT_EQ(states(true).size(), 3u);
  EXPECT_EQ(Worker("idle"), "idle-4");
}

TEST_F(SchedulerTest, AWorkerIsNeverForgottenBeforeItCountsAsLost) {
  forget_ms_ = 1;
  Restart();
  Worker("w");
  now_ += 3 * 200;  // three heartbeat intervals: still alive
  EXPECT_TRUE(scheduler_->ForgetWorkers()->empty());
  EXPECT_EQ((*scheduler_->Workers())[0].state, WorkerState::kAlive);
  now_ += 1;
  EXPECT_EQ(scheduler_->ForgetWorkers()->size(), 1u);
}

TEST_F(SchedulerTest, WithForgettingOffWorkersAreKeptForever) {
  forget_ms_ = 0;
  Restart();
  Worker("w");
  now_ += int64_t{365} * 24 * 3600 * 1000;
  EXPECT_TRUE(scheduler_->ForgetWorkers()->empty());
  EXPECT_EQ(scheduler_->Workers()->size(), 1u);
}

// A registration beyond --max-workers makes room by forgetting the longest silent worker
// that is gone or lost and holds nothing; when every one is alive or busy, it is refused
// and nothing changes.
TEST_F(SchedulerTest, ARegistrationBeyondTheLimitForgetsTheLongestSilentIdleWorkerOrIsRefused) {
  max_workers_ = 3;
  Restart();
  *scheduler_->Submit("name: one\ngame: nav5x5\nalice:\n  steps: 200\n", "one.yaml", 0, {});
  const std::string busy = Worker("busy");
  ASSERT_EQ(scheduler_->TryLease(busy, 1)->size(), 1u);
  now_ += 100;
  const std::string a = Worker("a");
  now_ += 100;
  const std::string b = Worker("b");
  auto ids = [&] {
    std::vector<std::string> out;
    const auto workers = scheduler_->Workers();  // kept: a range-for over *temporary dangles
    EXPECT_TRUE(workers.ok()) << workers.status();
    if (workers.ok()) {
      for (const auto& w : *workers) out.push_back(w.row.id);
    }
    return out;
  };
  const auto full = scheduler_->Register("c", 1);
  ASSERT_EQ(full.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(full.status().message().find("--max-workers is 3"), std::string::npos) << full.status();
  EXPECT_EQ(ids(), (std::vector<std::string>{"a-2", "b-3", "busy-1"}));
  // All three are silent past three heartbeats now; busy still holds its job, and a was
  // heard from before b.
  now_ += 3 * 200 + 1;
  const auto c = scheduler_->Register("c", 1);
  ASSERT_TRUE(c.ok()) << c.status();
  ASSERT_TRUE(c->forgotten.has_value());
  EXPECT_EQ(c->forgotten->id, a);
  EXPECT_EQ(c->forgotten->forgotten_ms, now_);
  EXPECT_EQ(ids(), (std::vector<std::string>{"b-3", "busy-1", c->worker_id}));
  // b says it stops: gone counts like lost, however recently heard from.
  ASSERT_TRUE(scheduler_->Heartbeat(b, {}).cancel.empty());
  EXPECT_TRUE(scheduler_->Leaving(b));
  const auto d = scheduler_->Register("d", 1);
  ASSERT_TRUE(d.ok()) << d.status();
  ASSERT_TRUE(d->forgotten.has_value());
  EXPECT_EQ(d->forgotten->id, b);
  // The forgotten rows are kept, and stay forgotten after a restart.
  Restart();
  EXPECT_EQ(ids(), (std::vector<std::string>{"busy-1", c->worker_id, d->worker_id}));
  EXPECT_EQ(scheduler_->Workers(/*all=*/true)->size(), 5u);
}

}  // namespace
}  // namespace tells
