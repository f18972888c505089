// The calls the hub holds (service_hub.h): long-poll leases and Watch streams.
#include <spdlog/spdlog.h>

#include "server/rpc_util.h"
#include "server/service_hub.h"

namespace tells {

LeaseCall::LeaseCall(grpc::CallbackServerContext* ctx, Scheduler* s, ServiceHub* hub,
                     const v1::LeaseRequest& req, v1::LeaseReply* reply)
    : ctx_(ctx),
      scheduler_(s),
      hub_(hub),
      req_(req),
      reply_(reply),
      deadline_(HubClock::now() + std::chrono::milliseconds(req.wait_ms())) {}

bool LeaseCall::TryFill(bool final_try) {
  grpc::Status done = grpc::Status::OK;
  {
    absl::MutexLock lock(&mu_);
    if (cancelled_ || ctx_->IsCancelled()) {
      done = grpc::Status::CANCELLED;
    } else {
      auto leases = scheduler_->TryLease(req_.worker_id(), req_.max_jobs());
      if (!leases.ok()) {
        done = ToGrpc(leases.status());
      } else {
        if (leases->empty() && !final_try) return false;
        AddLeases(*leases, req_.worker_id(), reply_->mutable_jobs());
        for (const auto& l : *leases) granted_.emplace_back(l.job_id, l.lease_id);
      }
    }
  }
  Finish(done);
  return true;
}

void LeaseCall::OnCancel() {
  std::vector<std::pair<int64_t, int64_t>> granted;
  {
    absl::MutexLock lock(&mu_);
    cancelled_ = true;
    granted.swap(granted_);
  }
  for (const auto& [job, lease] : granted) {
    const auto back =
        scheduler_->Fail(req_.worker_id(), job, lease, "lease call cancelled", /*hand_back=*/true);
    if (back.ok() && *back)
      spdlog::info("job {} handed back: the lease call to {} was cancelled", job, req_.worker_id());
  }
  hub_->Wake();  // a parked call is finished now, not at its deadline
}

bool WatchCall::Poll(HubClock::time_point now) {
  if (writing_) return false;
  if (ctx_->IsCancelled()) {
    Finish(grpc::Status::CANCELLED);
    return true;
  }
  if (last_written_) {
    Finish(grpc::Status::OK);
    return true;
  }
  auto info = scheduler_->GetSweep(sweep_id_, "");
  if (!info.ok()) {
    Finish(ToGrpc(info.status()));
    return true;
  }
  const bool over = IsOver(info->state);
  if (now < next_ && !over) return false;
  msg_.Clear();
  Fill(*info, &msg_);
  last_written_ = over;
  writing_ = true;
  next_ = now + std::chrono::milliseconds(interval_);
  StartWrite(&msg_);
  return false;
}

void WatchCall::OnWriteDone(bool ok) { hub_->WatchWriteDone(this, ok); }
void WatchCall::OnCancel() { hub_->WakeWatches(); }

}  // namespace tells
