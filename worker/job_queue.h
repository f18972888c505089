// The worker's jobs: those leased and waiting for a slot, and those running, with how
// many to hold ahead of the slots.
//
// A worker holds (queued or running) about 400 ms of work per slot at the jobs' recent
// pace, at least 2 a slot (one ahead, so a slot never waits for a lease round trip) and
// at most 64: short jobs then come many to a call, and long ones are not hoarded while
// other workers idle. Results going back top the queue up (CompleteBatch leases with
// them); the leaser asks on its own only when the queue runs low.
//
// Thread-safety: every method may be called from any thread (one mutex).
#pragma once

#include <atomic>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "tells/v1/tells.pb.h"

namespace tells {

// A held job's controls, shared with the slot that runs it.
struct HeldJob {
  int64_t lease_id = 0;
  std::atomic<double> fraction{0.0};  // progress, for heartbeats
  std::atomic<bool> cancel{false};    // the coordinator said to stop it
};

class JobQueue {
 public:
  explicit JobQueue(int slots) : slots_(slots) {}

  // How many more jobs to ask for, counted as asked for until Answered(n); 0 once closed.
  int Ask();
  void Answered(int asked);
  // Takes jobs a Lease or CompleteBatch call leased; once closed, gives them back (to be
  // handed back to the coordinator).
  std::vector<v1::LeasedJob> Add(google::protobuf::RepeatedPtrField<v1::LeasedJob>* jobs);
  // The queue runs low: ask for more without waiting for results to ride on.
  bool Low() const;
  // Waits until the queue runs low or is closed, for at most `timeout`.
  void WaitLow(absl::Duration timeout);

  // For a slot: the next job (it counts as running from now on) and its controls; waits
  // for at most `timeout`; nullopt if none came or the queue is closed.
  std::optional<std::pair<v1::LeasedJob, std::shared_ptr<HeldJob>>> Take(absl::Duration timeout);
  // A slot is done running a job that took `ms`. Returns whether nothing is held any more.
  bool Ran(double ms);
  // A job is no longer held (its result is on its way, or it failed or was handed back).
  void Release(int64_t job_id);
  // Nothing is queued or running: no result will follow soon.
  bool Idle() const;

  // The coordinator said to stop this job.
  void Cancel(int64_t job_id);
  // Every held job (queued or running) with its lease and progress, for heartbeats.
  std::vector<v1::Progress> Held() const;
  // From now on Ask gives 0, Add and Take refuse, and the queued jobs are given back.
  std::vector<v1::LeasedJob> Close();
  bool closed() const;

  int Hold() const;  // how many jobs to hold now (above)

 private:
  int HoldLocked() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  bool LowLocked() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const int slots_;
  mutable absl::Mutex mu_;
  std::deque<v1::LeasedJob> queue_ ABSL_GUARDED_BY(mu_);                   // leased, not started
  std::map<int64_t, std::shared_ptr<HeldJob>> held_ ABSL_GUARDED_BY(mu_);  // queued or running, by job
  int busy_ ABSL_GUARDED_BY(mu_) = 0;                                      // slots running a job
  int asking_ ABSL_GUARDED_BY(mu_) = 0;     // jobs asked for by calls in flight
  double job_ms_ ABSL_GUARDED_BY(mu_) = 0;  // moving average of run times; 0 until one ran
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace tells
