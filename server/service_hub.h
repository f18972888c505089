// The calls that wait (long-poll leases, Watch streams) and the one thread that serves
// them when woken or when one is due, and ticks the scheduler: lease expiry every
// 100 ms, forgetting silent workers every second. No gRPC handler blocks.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <list>
#include <thread>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "server/scheduler.h"
#include "tells/v1/tells.grpc.pb.h"

namespace tells {

using HubClock = std::chrono::steady_clock;
class ServiceHub;

// A Lease call parked until a job is available or its wait is over.
class LeaseCall final : public grpc::ServerUnaryReactor {
 public:
  LeaseCall(grpc::CallbackServerContext* ctx, Scheduler* s, ServiceHub* hub, const v1::LeaseRequest& req,
            v1::LeaseReply* reply);
  // Tries to lease now; finishes and returns true if the call is over.
  bool TryFill(bool final_try);
  // The worker gave up on the call (it is stopping, or its deadline passed): jobs leased
  // to it by this call never reached it, so they go back at once instead of waiting for
  // their leases to expire. Under mu_ with TryFill: either this sees the leases, or
  // TryFill sees the cancellation and leases nothing.
  void OnCancel() override;
  bool Expired(HubClock::time_point now) const { return now >= deadline_; }
  HubClock::time_point Deadline() const { return deadline_; }
  void OnDone() override { delete this; }

 private:
  grpc::CallbackServerContext* const ctx_;
  Scheduler* const scheduler_;
  ServiceHub* const hub_;
  const v1::LeaseRequest req_;
  v1::LeaseReply* const reply_;
  const HubClock::time_point deadline_;
  absl::Mutex mu_;
  bool cancelled_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<std::pair<int64_t, int64_t>> granted_ ABSL_GUARDED_BY(mu_);  // job, lease
};

// A Watch stream: a sweep's summary at the interval asked for, the last one as soon as
// the sweep ends. Its state is the hub's (every method but the overrides runs under the
// hub's lock).
class WatchCall final : public grpc::ServerWriteReactor<v1::SweepSummary> {
 public:
  WatchCall(grpc::CallbackServerContext* ctx, Scheduler* s, ServiceHub* hub, int64_t sweep_id,
            int interval_ms)
      : ctx_(ctx), scheduler_(s), hub_(hub), sweep_id_(sweep_id), interval_(interval_ms) {}
  // Returns true when the call is over (and must be forgotten).
  bool Poll(HubClock::time_point now);
  void WriteDone(bool ok) {
    writing_ = false;
    if (!ok) last_written_ = true;
  }
  // When Poll next has something to do unless woken first (a write in flight wakes the
  // hub when it is done; an ended sweep or a cancelled call wakes it).
  HubClock::time_point Due() const { return writing_ ? HubClock::time_point::max() : next_; }
  void OnWriteDone(bool ok) override;
  void OnCancel() override;  // the client left: the call finishes now
  void OnDone() override { delete this; }

 private:
  grpc::CallbackServerContext* const ctx_;
  Scheduler* const scheduler_;
  ServiceHub* const hub_;
  const int64_t sweep_id_;
  const int interval_;
  v1::SweepSummary msg_;
  bool writing_ = false;
  bool last_written_ = false;
  HubClock::time_point next_ = HubClock::now();
};

class ServiceHub {
 public:
  explicit ServiceHub(Scheduler* scheduler);
  ~ServiceHub();
  // Finishes every parked call and stops the thread. Idempotent.
  void Stop();
  // Jobs may be available: serve parked leases now.
  void Wake();
  // Sweeps may have changed, or a watch's client left: update Watch streams now (a
  // finished sweep's last update goes out at once instead of at the next interval).
  void WakeWatches();
  void Park(LeaseCall* call);
  void Add(WatchCall* call);
  void WatchWriteDone(WatchCall* call, bool ok);

 private:
  void Loop();
  // Serves the parked calls whose turn it is; false once stopped.
  bool ServeLocked(bool woken, bool watches_woken) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The scheduler's periodic work (outside the lock).
  void TickScheduler(HubClock::time_point now, HubClock::time_point* last_forget);

  Scheduler* const scheduler_;
  absl::Mutex mu_;
  std::list<LeaseCall*> leases_ ABSL_GUARDED_BY(mu_);
  std::list<WatchCall*> watches_ ABSL_GUARDED_BY(mu_);
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  bool wake_ ABSL_GUARDED_BY(mu_) = false;
  bool wake_watches_ ABSL_GUARDED_BY(mu_) = false;
  std::thread thread_;
};

}  // namespace tells
