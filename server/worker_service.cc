// The worker service (services.h): registration, leases, heartbeats, completions.
#include <spdlog/spdlog.h>

#include "common/base/printable.h"
#include "common/base/status.h"
#include "common/base/strings.h"
#include "common/base/version.h"
#include "server/rpc_util.h"
#include "server/services.h"

namespace tells {

grpc::Status WorkerService::Identify(const std::string& worker_id, const std::string& secret,
                                     grpc::StatusCode unknown) {
  if (auto st = CheckWorkerId(worker_id); !st.ok()) return st;
  const absl::Status st = scheduler_->CheckWorker(worker_id, secret);
  if (st.code() == absl::StatusCode::kNotFound) return grpc::Status(unknown, std::string(st.message()));
  if (!st.ok()) spdlog::warn("call refused: {}", std::string(st.message()));
  return ToGrpc(st);
}

grpc::ServerUnaryReactor* WorkerService::Register(grpc::CallbackServerContext* ctx,
                                                  const v1::RegisterRequest* req, v1::RegisterReply* reply) {
  return Unary(ctx, auth_, AuthRole::kWorker, [&]() -> grpc::Status {
    if (req->slots() < 1 || req->slots() > 1024) return Invalid("slots", "must be in [1, 1024]");
    if (auto st = CheckName(req->name()); !st.ok()) return Invalid("name", MessageOf(st));
    if (!req->version().empty() && req->version() != kTrainingVersion) {
      return grpc::Status(
          grpc::StatusCode::FAILED_PRECONDITION,
          Cat("worker runs training version ", req->version(), ", coordinator expects ", kTrainingVersion));
    }
    auto r = scheduler_->Register(req->name(), req->slots(), req->resume_worker_id(), req->resume_secret());
    if (!r.ok()) return ToGrpc(r.status());
    if (r->forgotten) {
      spdlog::info("worker {} forgotten to make room (--max-workers): not heard from for {} s",
                   r->forgotten->id, (r->forgotten->forgotten_ms - r->forgotten->last_seen_ms) / 1000);
    }
    spdlog::info("worker {} {} with {} slots", r->worker_id, r->resumed ? "registered again" : "registered",
                 req->slots());
    reply->set_worker_id(r->worker_id);
    reply->set_worker_secret(r->secret);
    reply->set_resumed(r->resumed);
    reply->set_heartbeat_ms(static_cast<int32_t>(r->heartbeat_ms));
    reply->set_lease_ms(static_cast<int32_t>(r->lease_ms));
    return grpc::Status::OK;
  });
}

grpc::ServerUnaryReactor* WorkerService::Lease(grpc::CallbackServerContext* ctx, const v1::LeaseRequest* req,
                                               v1::LeaseReply* reply) {
  grpc::Status st = Authorize(auth_, ctx, AuthRole::kWorker);
  if (st.ok() && (req->max_jobs() < 1 || req->max_jobs() > 64))
    st = Invalid("max_jobs", "must be in [1, 64]");
  if (st.ok() && (req->wait_ms() < 0 || req->wait_ms() > 60000))
    st = Invalid("wait_ms", "must be in [0, 60000]");
  if (st.ok()) st = Identify(req->worker_id(), req->worker_secret(), grpc::StatusCode::NOT_FOUND);
  if (!st.ok()) {
    auto* r = ctx->DefaultReactor();
    r->Finish(st);
    return r;
  }
  auto* call = new LeaseCall(ctx, scheduler_, hub_, *req, reply);
  if (!call->TryFill(req->wait_ms() == 0)) hub_->Park(call);
  return call;
}

grpc::ServerUnaryReactor* WorkerService::Heartbeat(grpc::CallbackServerContext* ctx,
                                                   const v1::HeartbeatRequest* req,
                                                   v1::HeartbeatReply* reply) {
  return Unary(ctx, auth_, AuthRole::kWorker, [&]() -> grpc::Status {
    // An unknown worker is answered, below, with `reregister`.
    if (auto st = Identify(req->worker_id(), req->worker_secret(), grpc::StatusCode::OK); !st.ok()) return st;
    std::vector<RunningJob> running;
    for (const auto& p : req->running())
      running.push_back(RunningJob{p.job_id(), p.lease_id(), p.fraction()});
    // Logged once: a retried heartbeat, or one from an unknown worker, changes nothing.
    if (req->stopping() && scheduler_->Leaving(req->worker_id())) {
      spdlog::info("worker {} is stopping", req->worker_id());
    }
    const std::vector<int64_t> delivering(req->delivering().begin(), req->delivering().end());
    const HeartbeatResult r =
        scheduler_->Heartbeat(req->worker_id(), running, req->holds_all() ? &delivering : nullptr);
    for (int64_t id : r.requeued) {
      spdlog::warn("job {} requeued: {} does not hold it (its lease reply was lost)", id, req->worker_id());
    }
    for (int64_t id : r.cancel) reply->add_cancel(id);
    reply->set_reregister(r.reregister);
    return grpc::Status::OK;
  });
}

grpc::ServerUnaryReactor* WorkerService::Complete(grpc::CallbackServerContext* ctx,
                                                  const v1::CompleteRequest* req, v1::CompleteReply* reply) {
  auto* reactor = ctx->DefaultReactor();
  grpc::Status st = Authorize(auth_, ctx, AuthRole::kWorker);
  if (st.ok()) st = Identify(req->worker_id(), req->worker_secret(), grpc::StatusCode::UNAUTHENTICATED);
  if (st.ok() && req->job_id() <= 0) st = Invalid("job_id", "must be positive");
  if (st.ok()) {
    auto c = Scheduler::ReadCompletion(req->worker_id(), req->job_id(), req->lease_id(), req->key(),
                                       req->result());
    if (c.ok()) {
      writer_->Add(reactor, *std::move(c), reply);
      return reactor;
    }
    spdlog::warn("completion of job {} from {} refused: {}", req->job_id(), req->worker_id(),
                 std::string(c.status().message()));
    st = ToGrpc(c.status());
  }
  reactor->Finish(st);
  return reactor;
}

grpc::ServerUnaryReactor* WorkerService::CompleteBatch(grpc::CallbackServerContext* ctx,
                                                       const v1::CompleteBatchRequest* req,
                                                       v1::CompleteBatchReply* reply) {
  auto* reactor = ctx->DefaultReactor();
  grpc::Status st = Authorize(auth_, ctx, AuthRole::kWorker);
  if (st.ok()) st = Identify(req->worker_id(), req->worker_secret(), grpc::StatusCode::UNAUTHENTICATED);
  if (st.ok() && (req->results_size() < 1 || req->results_size() > kMaxBatch))
    st = Invalid("results", Cat("must hold 1 to ", kMaxBatch, " results"));
  if (st.ok() && (req->lease_max_jobs() < 0 || req->lease_max_jobs() > 64))
    st = Invalid("lease_max_jobs", "must be in [0, 64]");
  if (!st.ok()) {
    reactor->Finish(st);
    return reactor;
  }
  // Each result is checked on its own: a damaged one is refused, the others are recorded.
  std::vector<Completion> completions;
  std::vector<int> slots;
  completions.reserve(req->results_size());
  slots.reserve(req->results_size());
  for (int i = 0; i < req->results_size(); ++i) {
    const v1::CompletedJob& r = req->results(i);
    auto* outcome = reply->add_outcomes();
    outcome->set_job_id(r.job_id());
    absl::StatusOr<Completion> c = absl::InvalidArgumentError("job_id: must be positive");
    if (r.job_id() > 0)
      c = Scheduler::ReadCompletion(req->worker_id(), r.job_id(), r.lease_id(), r.key(), r.result());
    if (!c.ok()) {
      spdlog::warn("completion of job {} from {} refused: {}", r.job_id(), req->worker_id(),
                   std::string(c.status().message()));
      outcome->set_code(static_cast<int32_t>(c.status().code()));
      outcome->set_error(std::string(c.status().message()));
      continue;
    }
    completions.push_back(*std::move(c));
    slots.push_back(i);
  }
  if (completions.empty()) {
    reactor->Finish(grpc::Status::OK);
    return reactor;
  }
  writer_->AddBatch(ctx, reactor, std::move(completions), std::move(slots), req->lease_max_jobs(), reply);
  return reactor;
}

grpc::ServerUnaryReactor* WorkerService::Fail(grpc::CallbackServerContext* ctx, const v1::FailRequest* req,
                                              v1::FailReply* /*reply*/) {
  return Unary(ctx, auth_, AuthRole::kWorker, [&]() -> grpc::Status {
    if (auto st = Identify(req->worker_id(), req->worker_secret(), grpc::StatusCode::NOT_FOUND); !st.ok())
      return st;
    if (req->job_id() <= 0) return Invalid("job_id", "must be positive");
    // A worker hands jobs back only when it stops: it gets no new ones meanwhile.
    if (req->hand_back()) (void)scheduler_->Leaving(req->worker_id());
    auto changed =
        scheduler_->Fail(req->worker_id(), req->job_id(), req->lease_id(), req->error(), req->hand_back());
    if (!changed.ok()) return ToGrpc(changed.status());
    if (*changed) {  // a stale report changes nothing and is not logged as a state change
      spdlog::info("job {} {} by {}{}", req->job_id(), req->hand_back() ? "handed back" : "failed",
                   req->worker_id(), req->hand_back() ? "" : Cat(": ", req->error().substr(0, 500)));
      if (!req->hand_back()) hub_->WakeWatches();  // its last attempt may have ended the sweep
    }
    return grpc::Status::OK;
  });
}

}  // namespace tells
