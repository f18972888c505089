#include "server/service_hub.h"

#include <spdlog/spdlog.h>

#include <algorithm>

#include "common/base/process.h"

namespace tells {
namespace {

// How often the hub ticks the scheduler: lease expiry, and the leases written behind.
constexpr auto kTickEvery = std::chrono::milliseconds(100);
// Workers are forgotten after at least a second of silence: looking once a second is enough.
constexpr auto kForgetEvery = std::chrono::seconds(1);

}  // namespace

ServiceHub::ServiceHub(Scheduler* scheduler) : scheduler_(scheduler), thread_([this] { Loop(); }) {}

ServiceHub::~ServiceHub() { Stop(); }

void ServiceHub::Stop() {
  {
    absl::MutexLock lock(&mu_);
    if (stop_) return;
    stop_ = true;
  }
  if (thread_.joinable()) thread_.join();
}

void ServiceHub::Wake() {
  absl::MutexLock lock(&mu_);
  wake_ = true;
}

void ServiceHub::WakeWatches() {
  absl::MutexLock lock(&mu_);
  if (!watches_.empty()) wake_watches_ = true;
}

void ServiceHub::Park(LeaseCall* call) {
  {
    absl::MutexLock lock(&mu_);
    if (!stop_) {
      leases_.push_back(call);
      wake_ = true;  // a job may have become pending between its first try and now
      return;
    }
  }
  call->TryFill(true);
}

void ServiceHub::Add(WatchCall* call) {
  absl::MutexLock lock(&mu_);
  watches_.push_back(call);
  wake_watches_ = true;  // its first update goes out now
}

void ServiceHub::WatchWriteDone(WatchCall* call, bool ok) {
  absl::MutexLock lock(&mu_);
  call->WriteDone(ok);
  wake_watches_ = true;  // an update held back while this write ran may be due (the last one)
}

void ServiceHub::Loop() {
  NameThisThread("tells-hub");
  auto last_tick = HubClock::now();
  auto last_forget = last_tick;
  mu_.Lock();
  while (true) {
    // Asleep until the first deadline (a parked lease's wait, a watch's next update, the
    // next tick) unless woken: by jobs becoming pending, a sweep changing, a write
    // finishing, a call being cancelled, or Stop.
    auto until = last_tick + kTickEvery;
    for (const LeaseCall* call : leases_) until = std::min(until, call->Deadline());
    for (const WatchCall* call : watches_) until = std::min(until, call->Due());
    auto woken = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return stop_ || wake_ || wake_watches_; };
    mu_.AwaitWithTimeout(absl::Condition(&woken), absl::FromChrono(until - HubClock::now()));
    const bool leases_woken = std::exchange(wake_, false);
    const bool watches_woken = std::exchange(wake_watches_, false);
    if (!ServeLocked(leases_woken, watches_woken)) break;
    const auto now = HubClock::now();
    if (now - last_tick >= kTickEvery) {
      last_tick = now;
      mu_.Unlock();
      TickScheduler(now, &last_forget);
      mu_.Lock();
    }
  }
  mu_.Unlock();
}

bool ServiceHub::ServeLocked(bool woken, bool watches_woken) {
  const bool stopping = stop_;
  const auto now = HubClock::now();
  for (auto it = leases_.begin(); it != leases_.end();) {
    LeaseCall* call = *it;
    const bool final_try = stopping || call->Expired(now);
    // After a wake-up every parked call tries the scheduler; otherwise only deadlines matter.
    if ((woken || final_try) && call->TryFill(final_try)) {
      it = leases_.erase(it);
    } else {
      ++it;
    }
  }
  for (auto it = watches_.begin(); it != watches_.end();) {
    if (stopping) {
      (*it)->Finish(grpc::Status(grpc::StatusCode::UNAVAILABLE, "coordinator shutting down"));
      it = watches_.erase(it);
    } else if ((watches_woken || now >= (*it)->Due()) && (*it)->Poll(now)) {
      // Polled only when something may have changed or an update is due: a sweep that
      // ends wakes its watches (WakeWatches), the ticks do not look.
      it = watches_.erase(it);
    } else {
      ++it;
    }
  }
  return !stopping;
}

void ServiceHub::TickScheduler(HubClock::time_point now, HubClock::time_point* last_forget) {
  std::vector<ExpiredLease> expired;
  if (auto st = scheduler_->Tick(&expired); !st.ok())
    spdlog::error("lease expiry failed: {}", std::string(st.message()));
  for (const auto& e : expired) {
    spdlog::warn("job {} requeued: its lease to {} expired without a heartbeat", e.job_id, e.worker_id);
  }
  if (now - *last_forget < kForgetEvery) return;
  *last_forget = now;
  const auto gone = scheduler_->ForgetWorkers();
  if (!gone.ok()) {
    spdlog::error("forgetting workers failed: {}", std::string(gone.status().message()));
    return;
  }
  for (const auto& w : *gone) {
    spdlog::info("worker {} forgotten: not heard from for {} s", w.id,
                 (w.forgotten_ms - w.last_seen_ms) / 1000);
  }
}

}  // namespace tells
