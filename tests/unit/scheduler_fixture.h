// What the scheduler tests share: a small sweep, a store that can fail its writes, and
// a scheduler on the in-memory store with a fake clock.
#pragma once

#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "server/scheduler.h"
#include "worker/job/run.h"

namespace tells {

inline const char* const kSweep = R"(name: tiny
game: nav5x5
alice:
  beta: [0.025, -0.025]
  steps: 300
bob:
  per_alice: 2
  steps: 300
  eval_episodes: 20
)";

// A store that can be told to fail its next writes (a full disk).
class FlakyStore final : public Store {
 public:
  explicit FlakyStore(Store* inner) : inner_(inner) {}
  int fail_next = 0;
  absl::Status failure = absl::ResourceExhaustedError("disk full");
  absl::Status Apply(const Batch& b) override {
    if (fail_next > 0) {
      --fail_next;
      return failure;
    }
    return inner_->Apply(b);
  }
  absl::StatusOr<Snapshot> Load() override { return inner_->Load(); }
  absl::StatusOr<std::optional<ResultRow>> GetResult(const std::string& k) override {
    return inner_->GetResult(k);
  }
  absl::StatusOr<std::optional<std::string>> GetPolicy(const std::string& d) override {
    return inner_->GetPolicy(d);
  }
  absl::StatusOr<WorkerRows> GetWorkers(size_t forgotten_limit) override {
    return inner_->GetWorkers(forgotten_limit);
  }
  absl::StatusOr<bool> HasResult(const std::string& k) override { return inner_->HasResult(k); }
  absl::StatusOr<std::string> GetJobConfig(int64_t id) override { return inner_->GetJobConfig(id); }
  absl::StatusOr<std::map<int64_t, std::string>> GetSweepJobConfigs(int64_t s, int64_t first,
                                                                    int64_t last) override {
    return inner_->GetSweepJobConfigs(s, first, last);
  }
  absl::StatusOr<std::map<std::string, std::map<std::string, double>>> GetSweepMetrics(
      int64_t s, int64_t first, int64_t last) override {
    return inner_->GetSweepMetrics(s, first, last);
  }
  absl::StatusOr<std::pair<int64_t, int64_t>> MaxIds() override { return inner_->MaxIds(); }
  absl::Status Backup(const std::string& p) override { return inner_->Backup(p); }
  int checkpoints_asked = 0;
  void CheckpointSoon(bool /*idle*/) override { ++checkpoints_asked; }

 private:
  Store* inner_;
};

class SchedulerTest : public ::testing::Test {
 protected:
  void SetUp() override { Restart(); }
  void Restart() {
    scheduler_.reset();
    SchedulerOptions o;
    o.lease_ms = 1000;
    o.heartbeat_ms = 200;
    o.max_attempts = 2;
    o.forget_workers_ms = forget_ms_;
    o.max_workers = max_workers_;
    o.verify_fraction = verify_fraction_;
    o.verify_seed = "test-seed";
    o.now_ms = [this] { return now_; };
    scheduler_ = *Scheduler::Create(&flaky_, o);
  }
  std::string Worker(const std::string& name = "w") { return scheduler_->Register(name, 1)->worker_id; }
  static v1::Result Run(const Lease& l) {
    v1::Policy policy;
    EXPECT_TRUE(policy.ParseFromString(l.alice_policy));
    const AlicePolicy given = PolicyOf(policy);
    auto spec = ParseJobText(l.job_json, "lease", ".", l.alice_policy.empty() ? nullptr : &given);
    EXPECT_TRUE(spec.ok()) << spec.status();
    EXPECT_EQ(spec->key, l.key);
    return *RunJob(*spec);
  }
  int64_t Count(int64_t sweep, JobState s) {
    auto info = *scheduler_->GetSweep(sweep, "");
    return info.counts[s];
  }
  // Leases and completes everything until nothing is left; returns the number of jobs run.
  int Drain(const std::string& w) {
    int n = 0;
    while (true) {
      auto leases = *scheduler_->TryLease(w, 4);
      if (leases.empty()) return n;
      for (const auto& l : leases) {
        EXPECT_TRUE(*scheduler_->Complete(w, l.job_id, l.lease_id, l.key, Run(l)));
        ++n;
      }
    }
  }

  int64_t now_ = 1000000;
  int64_t forget_ms_ = 60000;
  size_t max_workers_ = 10000;
  double verify_fraction_ = 0.0;
  std::unique_ptr<Store> memory_ = NewMemoryStore();
  FlakyStore flaky_{memory_.get()};
  std::unique_ptr<Scheduler> scheduler_;
};

}  // namespace tells
