// The client service (services.h): sweeps, results, workers, export.
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "common/base/strings.h"
#include "server/rpc_util.h"
#include "server/services.h"

namespace tells {
namespace {

// Forgotten workers listed by `tells workers --all` when the request sets no limit.
constexpr size_t kForgottenListed = 1000;
// The most a submit may work on expanding its sweeps, whatever its deadline.
constexpr absl::Duration kMaxSubmit = absl::Seconds(60);

// Who made a call, for the log.
std::string Who(const Caller& c) { return c.name.empty() ? std::string("a caller without a token") : c.name; }

// An online backup of the database, streamed in chunks of 1 MiB from a temporary copy.
class ExportCall final : public grpc::ServerWriteReactor<v1::ExportChunk> {
 public:
  ExportCall(Scheduler* s) {
    path_ = (std::filesystem::temp_directory_path() /
             Cat("tells-export-", ::getpid(), "-", reinterpret_cast<uintptr_t>(this), ".db"))
                .string();
    if (auto st = s->Backup(path_); !st.ok()) {
      Finish(ToGrpc(st));
      return;
    }
    in_.open(path_, std::ios::binary);
    Next();
  }
  void OnWriteDone(bool ok) override {
    if (!ok) {
      Finish(grpc::Status::CANCELLED);
      return;
    }
    Next();
  }
  void OnDone() override {
    in_.close();
    std::error_code ec;
    std::filesystem::remove(path_, ec);
    delete this;
  }

 private:
  void Next() {
    buf_.resize(1 << 20);
    in_.read(buf_.data(), static_cast<std::streamsize>(buf_.size()));
    const auto n = in_.gcount();
    if (n <= 0) {
      Finish(grpc::Status::OK);
      return;
    }
    chunk_.set_data(buf_.data(), static_cast<size_t>(n));
    StartWrite(&chunk_);
  }
  std::string path_;
  std::ifstream in_;
  std::string buf_;
  v1::ExportChunk chunk_;
};

}  // namespace

grpc::ServerUnaryReactor* TellsService::Submit(grpc::CallbackServerContext* ctx, const v1::SubmitRequest* req,
                                               v1::SubmitReply* reply) {
  return Unary(ctx, auth_, AuthRole::kClient, [&](const Caller& caller) -> grpc::Status {
    if (req->sweep_yaml().empty()) return Invalid("sweep_yaml", "empty");
    if (req->priority() < -1000 || req->priority() > 1000)
      return Invalid("priority", "must be in [-1000, 1000]");
    if (req->request_id().size() > 128) return Invalid("request_id", "longer than 128 characters");
    Submission in;
    in.yaml = req->sweep_yaml();
    in.source = req->source().empty() ? "sweep.yaml" : req->source();
    in.priority = req->priority();
    in.files = std::map<std::string, std::string>(req->files().begin(), req->files().end());
    in.owner = caller.name;
    in.request_id = req->request_id();
    // The call's deadline, and at most kMaxSubmit of work whatever the client asked for.
    in.deadline = std::min(absl::FromChrono(ctx->deadline()), absl::Now() + kMaxSubmit);
    auto out = scheduler_->Submit(in);
    if (!out.ok()) {
      spdlog::warn("submit of {} by {} refused: {}", in.source, Who(caller),
                   std::string(out.status().message()));
      return ToGrpc(out.status());
    }
    for (const SweepInfo& info : out->sweeps) {
      if (out->retry) {
        spdlog::info("sweep {} '{}' submitted again by {} (request {}): the first submit's", info.row.id,
                     info.row.name, Who(caller), in.request_id);
      } else {
        spdlog::info("sweep {} '{}' submitted by {}: {} jobs, {} reused", info.row.id, info.row.name,
                     Who(caller), info.total, info.reused);
      }
      Fill(info, reply->add_sweeps());
    }
    *reply->mutable_sweep() = reply->sweeps(0);
    reply->set_retry(out->retry);
    return grpc::Status::OK;
  });
}

grpc::ServerUnaryReactor* TellsService::List(grpc::CallbackServerContext* ctx, const v1::ListRequest* /*req*/,
                                             v1::ListReply* reply) {
  return Unary(ctx, auth_, AuthRole::kClient, [&]() -> grpc::Status {
    for (const auto& s : scheduler_->List()) Fill(s, reply->add_sweeps());
    return grpc::Status::OK;
  });
}

grpc::ServerUnaryReactor* TellsService::Status(grpc::CallbackServerContext* ctx, const v1::SweepPage* req,
                                               v1::StatusReply* reply) {
  return Unary(ctx, auth_, AuthRole::kClient, [&] { return Page(scheduler_, *req, reply); });
}

grpc::ServerWriteReactor<v1::SweepSummary>* TellsService::Watch(grpc::CallbackServerContext* ctx,
                                                                const v1::WatchRequest* req) {
  grpc::Status st = Authorize(auth_, ctx, AuthRole::kClient);
  absl::StatusOr<SweepInfo> info = absl::UnknownError("");
  if (st.ok()) {
    info = Resolve(scheduler_, req->sweep());
    st = ToGrpc(info.status());
  }
  if (st.ok() && (req->interval_ms() < 0 || req->interval_ms() > 60000)) {
    st = Invalid("interval_ms", "must be in [0, 60000]");
  }
  const int interval = req->interval_ms() == 0 ? 500 : std::max(req->interval_ms(), 50);
  auto* call = new WatchCall(ctx, scheduler_, hub_, st.ok() ? info->row.id : 0, interval);
  if (!st.ok()) {
    call->Finish(st);
    return call;
  }
  hub_->Add(call);
  return call;
}

grpc::ServerUnaryReactor* TellsService::Cancel(grpc::CallbackServerContext* ctx, const v1::SweepRef* req,
                                               v1::CancelReply* reply) {
  return Unary(ctx, auth_, AuthRole::kClient, [&](const Caller& caller) -> grpc::Status {
    auto info = Resolve(scheduler_, *req);
    if (!info.ok()) return ToGrpc(info.status());
    // A client cancels its own sweeps; an admin anyone's.
    if (!caller.admin() && info->row.owner != caller.name) {
      spdlog::warn("cancel of sweep {} by {} refused: it is {}'s", info->row.id, Who(caller),
                   info->row.owner);
      return grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                          Cat("sweep ", info->row.id, " was submitted by ", info->row.owner,
                              ": only its owner or an admin token may cancel it"));
    }
    auto n = scheduler_->Cancel(info->row.id);
    if (!n.ok()) return ToGrpc(n.status());
    spdlog::info("sweep {} cancelled by {}: {} jobs stopped", info->row.id, Who(caller), *n);
    hub_->WakeWatches();  // the sweep is over: its watches say so now
    reply->set_cancelled(*n);
    auto after = scheduler_->GetSweep(info->row.id, "");
    if (after.ok()) Fill(*after, reply->mutable_sweep());
    return grpc::Status::OK;
  });
}

grpc::ServerUnaryReactor* TellsService::Results(grpc::CallbackServerContext* ctx, const v1::SweepPage* req,
                                                v1::ResultsReply* reply) {
  return Unary(ctx, auth_, AuthRole::kClient, [&] { return Page(scheduler_, *req, reply); });
}

grpc::ServerUnaryReactor* TellsService::Curves(grpc::CallbackServerContext* ctx, const v1::JobRef* req,
                                               v1::CurvesReply* reply) {
  return Unary(ctx, auth_, AuthRole::kClient, [&]() -> grpc::Status {
    if (req->job_id() <= 0) return Invalid("job_id", "must be positive");
    auto stored = scheduler_->Curves(req->job_id());
    if (!stored.ok()) return ToGrpc(stored.status());
    v1::Curves curves;
    if (!curves.ParseFromString(*stored))
      return grpc::Status(grpc::StatusCode::DATA_LOSS, "stored curves unreadable");
    reply->set_job_id(req->job_id());
    reply->mutable_curves()->Swap(curves.mutable_curves());
    return grpc::Status::OK;
  });
}

grpc::ServerUnaryReactor* TellsService::Policy(grpc::CallbackServerContext* ctx, const v1::JobRef* req,
                                               v1::PolicyReply* reply) {
  return Unary(ctx, auth_, AuthRole::kClient, [&]() -> grpc::Status {
    if (req->job_id() <= 0) return Invalid("job_id", "must be positive");
    auto stored = scheduler_->Policy(req->job_id());
    if (!stored.ok()) return ToGrpc(stored.status());
    if (!reply->mutable_policy()->ParseFromString(*stored)) {
      return grpc::Status(grpc::StatusCode::DATA_LOSS, "stored policy unreadable");
    }
    reply->set_job_id(req->job_id());
    return grpc::Status::OK;
  });
}

grpc::ServerUnaryReactor* TellsService::Workers(grpc::CallbackServerContext* ctx,
                                                const v1::WorkersRequest* req, v1::WorkersReply* reply) {
  return Unary(ctx, auth_, AuthRole::kClient, [&]() -> grpc::Status {
    if (req->limit() < 0 || req->limit() > 1000000) return Invalid("limit", "must be in [0, 1000000]");
    int64_t left_out = 0;
    auto workers = scheduler_->Workers(
        req->all(), req->limit() > 0 ? static_cast<size_t>(req->limit()) : kForgottenListed, &left_out);
    if (!workers.ok()) return ToGrpc(workers.status());
    reply->set_forgotten_left_out(left_out);
    for (const auto& w : *workers) Fill(w, reply->add_workers());
    return grpc::Status::OK;
  });
}

grpc::ServerUnaryReactor* TellsService::ClearQuarantine(grpc::CallbackServerContext* ctx,
                                                        const v1::WorkerRef* req, v1::WorkerInfo* reply) {
  return Unary(ctx, auth_, AuthRole::kAdmin, [&](const Caller& caller) -> grpc::Status {
    if (auto st = CheckWorkerId(req->worker_id()); !st.ok()) return st;
    auto w = scheduler_->ClearQuarantine(req->worker_id());
    if (!w.ok()) return ToGrpc(w.status());
    spdlog::info("worker {} cleared of its quarantine by {}", req->worker_id(), Who(caller));
    Fill(*w, reply);
    return grpc::Status::OK;
  });
}

grpc::ServerWriteReactor<v1::ExportChunk>* TellsService::Export(grpc::CallbackServerContext* ctx,
                                                                const v1::ExportRequest* /*req*/) {
  Caller caller;
  grpc::Status st = Authorize(auth_, ctx, AuthRole::kAdmin, &caller);  // the whole database, anyone's sweeps
  if (!st.ok()) {
    spdlog::warn("export refused: {}", st.error_message());
    struct Refused final : grpc::ServerWriteReactor<v1::ExportChunk> {
      void OnDone() override { delete this; }
    };
    auto* r = new Refused();
    r->Finish(st);
    return r;
  }
  spdlog::info("export started by {}", Who(caller));
  return new ExportCall(scheduler_);
}

}  // namespace tells
