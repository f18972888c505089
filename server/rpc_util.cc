#include "server/rpc_util.h"

#include "server/log_sink.h"

namespace tells {

std::optional<std::string> BearerToken(const grpc::CallbackServerContext* ctx) {
  const auto& md = ctx->client_metadata();
  auto it = md.find("authorization");
  if (it == md.end()) return std::nullopt;
  std::string v(it->second.data(), it->second.size());
  constexpr std::string_view kBearer = "Bearer ";
  if (v.rfind(kBearer, 0) == 0) v = v.substr(kBearer.size());
  return v;
}

grpc::Status Authorize(const Auth* auth, const grpc::CallbackServerContext* ctx, AuthRole role,
                       Caller* caller) {
  auto checked = auth->Check(BearerToken(ctx), role);
  if (!checked.ok()) return ToGrpc(checked.status());
  if (caller != nullptr) *caller = *std::move(checked);
  return grpc::Status::OK;
}

grpc::Status Invalid(std::string_view field, std::string_view why) {
  return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, Cat(field, ": ", why));
}

grpc::Status CheckWorkerId(const std::string& id) {
  if (id.empty()) return Invalid("worker_id", "required");
  if (id.size() > 256) return Invalid("worker_id", "longer than 256 characters");
  return grpc::Status::OK;
}

grpc::Status Bounded(const grpc::Status& st) {
  constexpr size_t kMax = 1024;
  const std::string& m = st.error_message();
  if (m.size() <= kMax) return st;
  size_t cut = kMax;
  while (cut > 0 && (static_cast<unsigned char>(m[cut]) & 0xC0) == 0x80) --cut;  // whole UTF-8 characters
  return grpc::Status(st.error_code(), Cat(m.substr(0, cut), "... (", m.size(), " bytes in all)"));
}

v1::Role ToProto(Role r) {
  switch (r) {
    case Role::kAlice:
      return v1::ROLE_ALICE;
    case Role::kBob:
      return v1::ROLE_BOB;
    case Role::kObserver:
      return v1::ROLE_OBSERVER;
  }
  return v1::ROLE_UNSPECIFIED;
}

v1::JobState ToProto(JobState s) { return static_cast<v1::JobState>(static_cast<int>(s)); }
v1::SweepState ToProto(SweepState s) {
  switch (s) {
    case SweepState::kRunning:
      return v1::SWEEP_STATE_RUNNING;
    case SweepState::kCancelling:
      return v1::SWEEP_STATE_CANCELLING;
    case SweepState::kDone:
      return v1::SWEEP_STATE_DONE;
    case SweepState::kFailed:
      return v1::SWEEP_STATE_FAILED;
    case SweepState::kCancelled:
      return v1::SWEEP_STATE_CANCELLED;
  }
  return v1::SWEEP_STATE_UNSPECIFIED;
}
v1::WorkerState ToProto(WorkerState s) {
  switch (s) {
    case WorkerState::kAlive:
      return v1::WORKER_STATE_ALIVE;
    case WorkerState::kLost:
      return v1::WORKER_STATE_LOST;
    case WorkerState::kGone:
      return v1::WORKER_STATE_GONE;
    case WorkerState::kForgotten:
      return v1::WORKER_STATE_FORGOTTEN;
    case WorkerState::kQuarantined:
      return v1::WORKER_STATE_QUARANTINED;
  }
  return v1::WORKER_STATE_UNSPECIFIED;
}

void Fill(const SweepInfo& in, v1::SweepSummary* out) {
  out->set_id(in.row.id);
  out->set_name(in.row.name);
  out->set_state(ToProto(in.state));
  out->set_priority(in.row.priority);
  out->set_created_unix_ms(in.row.created_ms);
  out->set_progress(in.progress);
  out->set_eta_seconds(in.eta_seconds);
  out->set_reused(in.reused);
  auto* c = out->mutable_counts();
  auto get = [&](JobState s) {
    auto it = in.counts.find(s);
    return it == in.counts.end() ? 0 : it->second;
  };
  c->set_blocked(get(JobState::kBlocked));
  c->set_pending(get(JobState::kPending));
  c->set_leased(get(JobState::kLeased));
  c->set_done(get(JobState::kDone));
  c->set_failed(get(JobState::kFailed));
  c->set_cancelled(get(JobState::kCancelled));
  c->set_total(in.total);
}

void Fill(JobInfo&& in, v1::JobSummary* out) {
  out->set_id(in.row.id);
  out->set_sweep_id(in.row.sweep_id);
  out->set_role(ToProto(in.row.role));
  out->set_state(ToProto(in.row.state));
  out->set_key(std::move(in.row.key));
  out->set_config_json(std::move(in.row.config_json));
  out->set_alice_job(in.row.alice_job);
  out->set_attempts(in.row.attempts);
  out->set_worker(std::move(in.row.worker));
  out->set_progress(in.progress);
  out->set_error(std::move(in.row.error));
  out->set_verified(in.row.verified);
  for (const auto& [k, v] : in.metrics) (*out->mutable_metrics())[k] = v;
  std::map<std::string, double>().swap(in.metrics);
}

void Fill(const WorkerInfo& w, v1::WorkerInfo* out) {
  out->set_id(w.row.id);
  out->set_name(w.row.name);
  out->set_slots(w.row.slots);
  out->set_running(w.running);
  out->set_last_seen_unix_ms(w.row.last_seen_ms);
  out->set_state(ToProto(w.state));
  out->set_completed(w.row.completed);
  out->set_quarantine_reason(w.row.quarantine_reason);
}

absl::StatusOr<SweepInfo> Resolve(Scheduler* s, const v1::SweepRef& ref) {
  if (ref.sweep_id() < 0) return absl::InvalidArgumentError("sweep_id: must be positive");
  if (ref.sweep_id() == 0 && ref.name().empty())
    return absl::InvalidArgumentError("sweep: give an id or a name");
  return s->GetSweep(ref.sweep_id(), ref.name());
}

namespace {

constexpr int kMaxPage = 10000;
constexpr size_t kMaxPageBytes = 3 << 20;

template <class Reply>
grpc::Status PageOf(Scheduler* s, const v1::SweepPage& req, bool with_metrics, Reply* reply) {
  if (req.after_job() < 0) return Invalid("after_job", "must not be negative");
  if (req.max_jobs() < 0 || req.max_jobs() > kMaxPage)
    return Invalid("max_jobs", Cat("must be between 1 and ", kMaxPage, " (0: the whole sweep, if it fits)"));
  v1::SweepRef ref;
  ref.set_sweep_id(req.sweep_id());
  ref.set_name(req.name());
  auto info = Resolve(s, ref);
  if (!info.ok()) return ToGrpc(info.status());
  // A caller that does not page (max_jobs 0) gets the whole sweep, or a clear refusal.
  if (req.max_jobs() == 0 && req.after_job() == 0 && info->total > kMaxPage) {
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        Cat("sweep ", info->row.id, " has ", info->total, " jobs, more than ", kMaxPage,
                            " in one reply: ask for pages (after_job, max_jobs)"));
  }
  // Read kChunk jobs at a time: what is read past the byte limit is read for nothing, and
  // held until the reply is built.
  constexpr size_t kChunk = 1000;
  size_t left = req.max_jobs() == 0 ? static_cast<size_t>(kMaxPage) : static_cast<size_t>(req.max_jobs());
  int64_t after = req.after_job();
  size_t bytes = 0;
  bool more = false;
  Fill(*info, reply->mutable_sweep());
  while (left > 0) {
    bool chunk_more = false;
    auto chunk = s->Jobs(info->row.id, with_metrics, after, std::min(left, kChunk), &chunk_more);
    if (!chunk.ok()) return ToGrpc(chunk.status());
    bool full = false;
    for (auto& j : *chunk) {
      if (bytes >= kMaxPageBytes) {  // at least one job a page, whatever its size
        full = true;
        break;
      }
      after = j.row.id;
      auto* out = reply->add_jobs();
      Fill(std::move(j), out);
      bytes += out->ByteSizeLong() + 4;  // and the field's tag and length
      --left;
    }
    more = full || chunk_more;
    if (full && req.max_jobs() == 0 && req.after_job() == 0) {  // asked for all of it: not a part
      return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                          Cat("sweep ", info->row.id, ": its ", info->total, " jobs are more than ",
                              kMaxPageBytes >> 20, " MiB in one reply: ask for pages (after_job, max_jobs)"));
    }
    if (full || !chunk_more) break;
  }
  reply->set_more(more);
  return grpc::Status::OK;
}

}  // namespace

grpc::Status Page(Scheduler* s, const v1::SweepPage& req, v1::StatusReply* reply) {
  return PageOf(s, req, /*with_metrics=*/false, reply);
}

grpc::Status Page(Scheduler* s, const v1::SweepPage& req, v1::ResultsReply* reply) {
  return PageOf(s, req, /*with_metrics=*/true, reply);
}

grpc::Status ToGrpc(const absl::Status& s) {
  if (s.ok()) return grpc::Status::OK;
  return Bounded(
      grpc::Status(static_cast<grpc::StatusCode>(static_cast<int>(s.code())), std::string(s.message())));
}

void AddLeases(const std::vector<Lease>& leases, const std::string& worker_id,
               google::protobuf::RepeatedPtrField<v1::LeasedJob>* out) {
  LogGroup lines;
  for (const auto& l : leases) {
    auto* j = out->Add();
    j->set_job_id(l.job_id);
    j->set_lease_id(l.lease_id);
    j->set_job_json(l.job_json);
    j->set_key(l.key);
    if (!l.alice_policy.empty() && !j->mutable_alice_policy()->ParseFromString(l.alice_policy)) {
      spdlog::error("job {}: its Alice's stored policy cannot be read", l.job_id);
    }
    spdlog::info("job {} leased to {} (lease {})", l.job_id, worker_id, l.lease_id);
  }
}

}  // namespace tells
