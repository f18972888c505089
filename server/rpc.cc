#include "server/rpc.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "common/base/process.h"
#include "common/base/strings.h"
#include "common/base/version.h"
#include "common/job/job.h"
#include "server/log_sink.h"

namespace tells {
namespace {

using Clock = std::chrono::steady_clock;

std::optional<std::string> BearerToken(const grpc::CallbackServerContext* ctx) {
  const auto& md = ctx->client_metadata();
  auto it = md.find("authorization");
  if (it == md.end()) return std::nullopt;
  std::string v(it->second.data(), it->second.size());
  constexpr std::string_view kBearer = "Bearer ";
  if (v.rfind(kBearer, 0) == 0) v = v.substr(kBearer.size());
  return v;
}

grpc::Status Authorize(const Auth* auth, const grpc::CallbackServerContext* ctx, AuthRole role) {
  return ToGrpc(auth->Check(BearerToken(ctx), role));
}

grpc::Status Invalid(std::string_view field, std::string_view why) {
  return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, Cat(field, ": ", why));
}

// A worker's id as Register gives it (its name, at most 200 characters, and a number):
// anything else is refused before it is looked up or written to the log.
grpc::Status CheckWorkerId(const std::string& id) {
  if (id.empty()) return Invalid("worker_id", "required");
  if (id.size() > 256) return Invalid("worker_id", "longer than 256 characters");
  return grpc::Status::OK;
}

// A status whose message fits in the trailers any client accepts (gRPC refuses received
// metadata past 8 KB by default, and the client then sees a transport error, not the
// message): messages quote what the caller sent, which can be far longer.
grpc::Status Bounded(const grpc::Status& st) {
  constexpr size_t kMax = 1024;
  const std::string& m = st.error_message();
  if (m.size() <= kMax) return st;
  size_t cut = kMax;
  while (cut > 0 && (static_cast<unsigned char>(m[cut]) & 0xC0) == 0x80) --cut;  // whole UTF-8 characters
  return grpc::Status(st.error_code(), Cat(m.substr(0, cut), "... (", m.size(), " bytes in all)"));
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

// Takes the job's strings (a page of thousands is held only once, in the reply).
void Fill(JobInfo&& in, v1::JobSummary* out) {
  out->set_id(in.row.id);
  out->set_sweep_id(in.row.sweep_id);
  out->set_role(in.row.role == Role::kAlice ? v1::ROLE_ALICE : v1::ROLE_BOB);
  out->set_state(ToProto(in.row.state));
  out->set_key(std::move(in.row.key));
  out->set_config_json(std::move(in.row.config_json));
  out->set_alice_job(in.row.alice_job);
  out->set_attempts(in.row.attempts);
  out->set_worker(std::move(in.row.worker));
  out->set_progress(in.progress);
  out->set_error(std::move(in.row.error));
  for (const auto& [k, v] : in.metrics) (*out->mutable_metrics())[k] = v;
  std::map<std::string, double>().swap(in.metrics);
}

absl::StatusOr<SweepInfo> Resolve(Scheduler* s, const v1::SweepRef& ref) {
  if (ref.sweep_id() < 0) return absl::InvalidArgumentError("sweep_id: must be positive");
  if (ref.sweep_id() == 0 && ref.name().empty())
    return absl::InvalidArgumentError("sweep: give an id or a name");
  return s->GetSweep(ref.sweep_id(), ref.name());
}

// A page of a sweep's jobs into a Status or Results reply: at most kMaxPage jobs, and no
// more than kMaxPageBytes of them, so that a reply fits a gRPC client's default limit
// (4 MiB) however large the jobs; `more` says the rest follows, after the last job sent.
constexpr int kMaxPage = 10000;
constexpr size_t kMaxPageBytes = 3 << 20;
template <class Reply>
grpc::Status Page(Scheduler* s, const v1::SweepPage& req, bool with_metrics, Reply* reply) {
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

// A unary call answered at once.
template <class F>
grpc::ServerUnaryReactor* Unary(grpc::CallbackServerContext* ctx, const Auth* auth, AuthRole role, F body) {
  auto* reactor = ctx->DefaultReactor();
  grpc::Status st = Authorize(auth, ctx, role);
  if (st.ok()) {
    try {
      st = body();
    } catch (const std::exception& e) {
      // A bug must not take the coordinator down; the call fails and the state is unchanged.
      spdlog::error("internal error: {}", e.what());
      st = grpc::Status(grpc::StatusCode::INTERNAL, Cat("internal error: ", e.what()));
    }
  }
  reactor->Finish(Bounded(st));
  return reactor;
}

}  // namespace

grpc::Status ToGrpc(const absl::Status& s) {
  if (s.ok()) return grpc::Status::OK;
  return Bounded(
      grpc::Status(static_cast<grpc::StatusCode>(static_cast<int>(s.code())), std::string(s.message())));
}

namespace {

// How often the hub ticks the scheduler: lease expiry, and the leases written behind.
constexpr auto kTickEvery = std::chrono::milliseconds(100);
// Workers are forgotten after at least a second of silence: looking once a second is enough.
constexpr auto kForgetEvery = std::chrono::seconds(1);
// Forgotten workers listed by `tells workers --all` when the request sets no limit.
constexpr size_t kForgottenListed = 1000;

// Puts leased jobs into a reply, one log line each.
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

}  // namespace

// ------------------------------------------------------------------ parked calls

class LeaseCall final : public grpc::ServerUnaryReactor {
 public:
  LeaseCall(grpc::CallbackServerContext* ctx, Scheduler* s, ServiceHub* hub, const v1::LeaseRequest& req,
            v1::LeaseReply* reply)
      : ctx_(ctx),
        scheduler_(s),
        hub_(hub),
        req_(req),
        reply_(reply),
        deadline_(Clock::now() + std::chrono::milliseconds(req.wait_ms())) {}

  // Tries to lease now; finishes and returns true if the call is over.
  bool TryFill(bool final_try) {
    std::unique_lock lock(mu_);
    if (cancelled_ || ctx_->IsCancelled()) {
      lock.unlock();
      Finish(grpc::Status::CANCELLED);
      return true;
    }
    auto leases = scheduler_->TryLease(req_.worker_id(), req_.max_jobs());
    if (!leases.ok()) {
      lock.unlock();
      Finish(ToGrpc(leases.status()));
      return true;
    }
    if (leases->empty() && !final_try) return false;
    AddLeases(*leases, req_.worker_id(), reply_->mutable_jobs());
    for (const auto& l : *leases) granted_.emplace_back(l.job_id, l.lease_id);
    lock.unlock();
    Finish(grpc::Status::OK);
    return true;
  }
  // The worker gave up on the call (it is stopping, or its deadline passed): jobs leased
  // to it by this call never reached it, so they go back at once instead of waiting for
  // their leases to expire. Under mu_ with TryFill: either this sees the leases, or
  // TryFill sees the cancellation and leases nothing.
  void OnCancel() override {
    std::vector<std::pair<int64_t, int64_t>> granted;
    {
      std::lock_guard lock(mu_);
      cancelled_ = true;
      granted.swap(granted_);
    }
    for (const auto& [job, lease] : granted) {
      const auto back =
          scheduler_->Fail(req_.worker_id(), job, lease, "lease call cancelled", /*hand_back=*/true);
      if (back.ok() && *back) {
        spdlog::info("job {} handed back: the lease call to {} was cancelled", job, req_.worker_id());
      }
    }
    hub_->Wake();  // a parked call is finished now, not at its deadline
  }
  bool Expired(Clock::time_point now) const { return now >= deadline_; }
  Clock::time_point Deadline() const { return deadline_; }
  void OnDone() override { delete this; }

 private:
  grpc::CallbackServerContext* ctx_;
  Scheduler* scheduler_;
  ServiceHub* hub_;
  v1::LeaseRequest req_;
  v1::LeaseReply* reply_;
  Clock::time_point deadline_;
  std::mutex mu_;
  bool cancelled_ = false;                            // guarded by mu_
  std::vector<std::pair<int64_t, int64_t>> granted_;  // job, lease; guarded by mu_
};

class WatchCall final : public grpc::ServerWriteReactor<v1::SweepSummary> {
 public:
  WatchCall(grpc::CallbackServerContext* ctx, Scheduler* s, ServiceHub* hub, int64_t sweep_id,
            int interval_ms)
      : ctx_(ctx), scheduler_(s), hub_(hub), sweep_id_(sweep_id), interval_(interval_ms) {}

  // Under the hub's lock. Returns true when the call is over (and must be forgotten).
  bool Poll(Clock::time_point now) {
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
    // Updates go out at the interval asked for, the last one as soon as the sweep ends.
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
  // Under the hub's lock.
  void WriteDone(bool ok) {
    writing_ = false;
    if (!ok) last_written_ = true;
  }
  // Under the hub's lock: when Poll next has something to do unless woken first (a write
  // in flight wakes the hub when it is done; an ended sweep or a cancelled call wakes it).
  Clock::time_point Due() const { return writing_ ? Clock::time_point::max() : next_; }
  void OnWriteDone(bool ok) override { hub_->WatchWriteDone(this, ok); }
  void OnCancel() override { hub_->WakeWatches(); }  // the client left: finish the call now
  void OnDone() override { delete this; }

 private:
  grpc::CallbackServerContext* ctx_;
  Scheduler* scheduler_;
  ServiceHub* hub_;
  int64_t sweep_id_;
  int interval_;
  v1::SweepSummary msg_;
  bool writing_ = false;
  bool last_written_ = false;
  Clock::time_point next_ = Clock::now();
};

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

ServiceHub::ServiceHub(Scheduler* scheduler) : scheduler_(scheduler), thread_([this] { Loop(); }) {}

ServiceHub::~ServiceHub() { Stop(); }

void ServiceHub::Stop() {
  {
    std::lock_guard lock(mu_);
    if (stop_) return;
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void ServiceHub::Wake() {
  {
    std::lock_guard lock(mu_);
    wake_ = true;
  }
  cv_.notify_all();
}

void ServiceHub::WakeWatches() {
  {
    std::lock_guard lock(mu_);
    if (watches_.empty()) return;
    wake_watches_ = true;
  }
  cv_.notify_all();
}

void ServiceHub::Park(LeaseCall* call) {
  bool parked = false;
  {
    std::lock_guard lock(mu_);
    if (!stop_) {
      leases_.push_back(call);
      wake_ = true;  // a job may have become pending between its first try and now
      parked = true;
    }
  }
  if (!parked) {
    call->TryFill(true);
    return;
  }
  cv_.notify_all();  // and the hub's next deadline may be this call's
}

void ServiceHub::Add(WatchCall* call) {
  {
    std::lock_guard lock(mu_);
    watches_.push_back(call);
    wake_watches_ = true;  // its first update goes out now
  }
  cv_.notify_all();
}

void ServiceHub::WatchWriteDone(WatchCall* call, bool ok) {
  {
    std::lock_guard lock(mu_);
    call->WriteDone(ok);
    wake_watches_ = true;  // an update held back while this write ran may be due (the last one)
  }
  cv_.notify_all();
}

void ServiceHub::Loop() {
  NameThisThread("tells-hub");
  auto last_tick = Clock::now();
  auto last_forget = last_tick;
  std::unique_lock lock(mu_);
  while (true) {
    // Asleep until the first deadline (a parked lease's wait, a watch's next update, the
    // next tick) unless woken: by jobs becoming pending, a sweep changing, a write
    // finishing, a call being cancelled, or Stop.
    auto until = last_tick + kTickEvery;
    for (const LeaseCall* call : leases_) until = std::min(until, call->Deadline());
    for (const WatchCall* call : watches_) until = std::min(until, call->Due());
    cv_.wait_until(lock, until, [&] { return stop_ || wake_ || wake_watches_; });
    const bool stopping = stop_;
    const bool woken = wake_;
    const bool watches_woken = wake_watches_;
    wake_ = false;
    wake_watches_ = false;
    const auto now = Clock::now();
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
    if (stopping) return;
    if (now - last_tick >= kTickEvery) {
      last_tick = now;
      lock.unlock();
      if (auto st = scheduler_->Tick(); !st.ok())
        spdlog::error("lease expiry failed: {}", std::string(st.message()));
      if (now - last_forget >= kForgetEvery) {
        last_forget = now;
        const auto gone = scheduler_->ForgetWorkers();
        if (!gone.ok()) {
          spdlog::error("forgetting workers failed: {}", std::string(gone.status().message()));
        } else {
          for (const auto& w : *gone) {
            spdlog::info("worker {} forgotten: not heard from for {} s", w.id,
                         (w.forgotten_ms - w.last_seen_ms) / 1000);
          }
        }
      }
      lock.lock();
    }
  }
}

// ------------------------------------------------------------------ completions

namespace {
constexpr auto kGatherFor = std::chrono::milliseconds(20);
constexpr size_t kGroupSize = 32;
constexpr int kMaxBatch = 256;  // results in one CompleteBatch call
}  // namespace

CompletionWriter::CompletionWriter(Scheduler* scheduler, std::function<void()> on_written)
    : scheduler_(scheduler), on_written_(std::move(on_written)), thread_([this] { Loop(); }) {}

CompletionWriter::~CompletionWriter() { Stop(); }

void CompletionWriter::Stop() {
  {
    std::lock_guard lock(mu_);
    if (stop_) return;
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void CompletionWriter::Add(grpc::ServerUnaryReactor* reactor, Completion completion,
                           v1::CompleteReply* reply) {
  Item item{reactor, reply, nullptr, {}, {}, {completion.job_id}, completion.worker_id, nullptr, 0};
  item.completions.push_back(std::move(completion));
  Enqueue(std::move(item));
}

void CompletionWriter::AddBatch(grpc::CallbackServerContext* ctx, grpc::ServerUnaryReactor* reactor,
                                std::vector<Completion> completions, std::vector<int> slots,
                                int lease_max_jobs, v1::CompleteBatchReply* reply) {
  Item item{reactor, nullptr, reply, std::move(completions), std::move(slots), {}, {}, ctx, lease_max_jobs};
  item.job_ids.reserve(item.completions.size());
  for (const auto& c : item.completions) item.job_ids.push_back(c.job_id);
  if (!item.completions.empty()) item.worker_id = item.completions.front().worker_id;
  Enqueue(std::move(item));
}

void CompletionWriter::Enqueue(Item item) {
  std::unique_lock lock(mu_);
  if (stop_) {
    lock.unlock();
    std::vector<Item> one;
    one.push_back(std::move(item));
    Write(std::move(one));
    return;
  }
  queued_ += item.completions.size();
  queue_.push_back(std::move(item));
  lock.unlock();
  cv_.notify_one();
}

void CompletionWriter::Loop() {
  NameThisThread("tells-writer");
  std::unique_lock lock(mu_);
  while (true) {
    cv_.wait(lock, [&] { return stop_ || !queue_.empty(); });
    if (queue_.empty() && stop_) return;
    // Let a group gather for a moment: workers deliver results on their own thread while
    // the next job runs, so a few milliseconds here cost no one anything, and one commit
    // of many results is far cheaper than many commits (WAL frames, index pages). But no
    // longer than until every job still out is in the group: the last results of a
    // sweep, or a lone one, are written at once.
    lock.unlock();
    const size_t out = scheduler_->LeasedJobs();  // the queued ones among them
    lock.lock();
    const size_t enough = std::min(kGroupSize, out);
    cv_.wait_for(lock, kGatherFor, [&] { return stop_ || queued_ >= enough; });
    std::vector<Item> items;
    items.swap(queue_);
    queued_ = 0;
    lock.unlock();
    Write(std::move(items));
    lock.lock();
  }
}

void CompletionWriter::Write(std::vector<Item> items) {
  LogGroup lines;  // a line per result, written together once the group is answered
  std::vector<Completion> group;
  for (auto& item : items) {
    for (auto& c : item.completions) group.push_back(std::move(c));
  }
  const size_t n = group.size();
  std::vector<absl::StatusOr<bool>> outcomes;
  try {
    outcomes = scheduler_->CompleteGroup(std::move(group));
  } catch (const std::exception& e) {
    // A bug must not take the coordinator down; the calls fail and the state is unchanged.
    spdlog::error("internal error: {}", e.what());
    outcomes.assign(n, absl::InternalError(Cat("internal error: ", e.what())));
  }
  size_t next = 0;
  for (const Item& item : items) {
    grpc::Status call_status = grpc::Status::OK;
    for (size_t k = 0; k < item.job_ids.size(); ++k) {
      const int64_t job_id = item.job_ids[k];
      const auto& outcome = outcomes[next++];
      if (!outcome.ok()) {
        spdlog::warn("completion of job {} from {} refused: {}", job_id, item.worker_id,
                     std::string(outcome.status().message()));
      } else if (*outcome) {
        spdlog::info("job {} done by {}", job_id, item.worker_id);
      } else {
        spdlog::info("job {}: duplicate completion from {} dropped", job_id, item.worker_id);
      }
      if (item.batch != nullptr) {
        auto* o = item.batch->mutable_outcomes(item.slots[k]);
        if (outcome.ok()) {
          o->set_accepted(*outcome);
        } else {
          o->set_code(static_cast<int32_t>(outcome.status().code()));
          o->set_error(std::string(outcome.status().message()));
        }
      } else if (outcome.ok()) {
        item.reply->set_accepted(*outcome);
      } else {
        call_status = ToGrpc(outcome.status());
      }
    }
    // Leases asked for with the results go out only once the results are recorded (a
    // Bob of one of these Alices may be among them). A call given up on leases nothing.
    if (item.batch != nullptr && item.lease_max_jobs > 0 && !item.ctx->IsCancelled()) {
      try {
        auto leases = scheduler_->TryLease(item.worker_id, item.lease_max_jobs);
        if (leases.ok()) {
          AddLeases(*leases, item.worker_id, item.batch->mutable_jobs());
        } else {
          spdlog::warn("leasing to {} with its results: {}", item.worker_id,
                       std::string(leases.status().message()));
        }
      } catch (const std::exception& e) {  // the results are recorded; the worker leases again
        spdlog::error("internal error: {}", e.what());
      }
    }
    item.reactor->Finish(call_status);
  }
  if (on_written_) on_written_();
}

// ------------------------------------------------------------------ client service

grpc::ServerUnaryReactor* TellsService::Submit(grpc::CallbackServerContext* ctx, const v1::SubmitRequest* req,
                                               v1::SubmitReply* reply) {
  return Unary(ctx, auth_, AuthRole::kClient, [&]() -> grpc::Status {
    if (req->sweep_yaml().empty()) return Invalid("sweep_yaml", "empty");
    if (req->priority() < -1000 || req->priority() > 1000)
      return Invalid("priority", "must be in [-1000, 1000]");
    std::map<std::string, std::string> files(req->files().begin(), req->files().end());
    const std::string source = req->source().empty() ? "sweep.yaml" : req->source();
    auto info = scheduler_->Submit(req->sweep_yaml(), source, req->priority(), files);
    if (!info.ok()) {
      spdlog::warn("submit of {} refused: {}", source, std::string(info.status().message()));
      return ToGrpc(info.status());
    }
    spdlog::info("sweep {} '{}' submitted: {} jobs, {} reused", info->row.id, info->row.name, info->total,
                 info->reused);
    Fill(*info, reply->mutable_sweep());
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
  return Unary(ctx, auth_, AuthRole::kClient, [&] { return Page(scheduler_, *req, false, reply); });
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
  return Unary(ctx, auth_, AuthRole::kClient, [&]() -> grpc::Status {
    auto info = Resolve(scheduler_, *req);
    if (!info.ok()) return ToGrpc(info.status());
    auto n = scheduler_->Cancel(info->row.id);
    if (!n.ok()) return ToGrpc(n.status());
    spdlog::info("sweep {} cancelled: {} jobs stopped", info->row.id, *n);
    hub_->WakeWatches();  // the sweep is over: its watches say so now
    reply->set_cancelled(*n);
    auto after = scheduler_->GetSweep(info->row.id, "");
    if (after.ok()) Fill(*after, reply->mutable_sweep());
    return grpc::Status::OK;
  });
}

grpc::ServerUnaryReactor* TellsService::Results(grpc::CallbackServerContext* ctx, const v1::SweepPage* req,
                                                v1::ResultsReply* reply) {
  return Unary(ctx, auth_, AuthRole::kClient, [&] { return Page(scheduler_, *req, true, reply); });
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
    for (const auto& w : *workers) {
      auto* out = reply->add_workers();
      out->set_id(w.row.id);
      out->set_name(w.row.name);
      out->set_slots(w.row.slots);
      out->set_running(w.running);
      out->set_last_seen_unix_ms(w.row.last_seen_ms);
      out->set_state(ToProto(w.state));
      out->set_completed(w.row.completed);
    }
    return grpc::Status::OK;
  });
}

grpc::ServerWriteReactor<v1::ExportChunk>* TellsService::Export(grpc::CallbackServerContext* ctx,
                                                                const v1::ExportRequest* /*req*/) {
  grpc::Status st = Authorize(auth_, ctx, AuthRole::kClient);
  if (!st.ok()) {
    struct Refused final : grpc::ServerWriteReactor<v1::ExportChunk> {
      void OnDone() override { delete this; }
    };
    auto* r = new Refused();
    r->Finish(st);
    return r;
  }
  spdlog::info("export started");
  return new ExportCall(scheduler_);
}

// ------------------------------------------------------------------ worker service

grpc::ServerUnaryReactor* WorkerService::Register(grpc::CallbackServerContext* ctx,
                                                  const v1::RegisterRequest* req, v1::RegisterReply* reply) {
  return Unary(ctx, auth_, AuthRole::kWorker, [&]() -> grpc::Status {
    if (req->slots() < 1 || req->slots() > 1024) return Invalid("slots", "must be in [1, 1024]");
    if (req->name().size() > 200) return Invalid("name", "longer than 200 characters");
    if (!req->version().empty() && req->version() != kTrainingVersion) {
      return grpc::Status(
          grpc::StatusCode::FAILED_PRECONDITION,
          Cat("worker runs training version ", req->version(), ", coordinator expects ", kTrainingVersion));
    }
    auto r = scheduler_->Register(req->name(), req->slots());
    if (!r.ok()) return ToGrpc(r.status());
    if (r->forgotten) {
      spdlog::info("worker {} forgotten to make room (--max-workers): not heard from for {} s",
                   r->forgotten->id, (r->forgotten->forgotten_ms - r->forgotten->last_seen_ms) / 1000);
    }
    spdlog::info("worker {} registered with {} slots", r->worker_id, req->slots());
    reply->set_worker_id(r->worker_id);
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
  if (st.ok()) st = CheckWorkerId(req->worker_id());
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
    if (auto st = CheckWorkerId(req->worker_id()); !st.ok()) return st;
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
  if (st.ok()) st = CheckWorkerId(req->worker_id());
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
  if (st.ok()) st = CheckWorkerId(req->worker_id());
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
    if (auto st = CheckWorkerId(req->worker_id()); !st.ok()) return st;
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
