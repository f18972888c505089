#include "worker/daemon.h"

#include <grpcpp/grpcpp.h>

#include <poll.h>
#include <sys/resource.h>
#include <time.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <optional>
#include <random>
#include <set>
#include <string_view>
#include <thread>
#include <vector>

#include "common/base/files.h"
#include "common/base/process.h"
#include "common/base/strings.h"
#include "common/base/version.h"
#include "nlohmann/json.hpp"
#include "tells/v1/tells.grpc.pb.h"
#include "worker/job/run.h"

namespace tells {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

// A log line: local time to the millisecond, the program, the message.
std::string LogLine(const std::string& msg) {
  const auto now = std::chrono::system_clock::now();
  const auto t = std::chrono::system_clock::to_time_t(now);
  const auto ms =
      std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count() % 1000;
  char buf[48];
  tm local{};
  localtime_r(&t, &local);
  const size_t n = std::strftime(buf, sizeof buf, "%Y-%m-%d %H:%M:%S", &local);
  std::snprintf(buf + n, sizeof buf - n, ".%03d", static_cast<int>(ms));
  return Cat(buf, " tells-worker ", msg, "\n");
}

// Lines go out in one write each (stderr is unbuffered), several at once where a burst is
// known (a delivery's outcomes): a system call costs a few microseconds on these VMs.
void WriteLog(const std::string& lines) {
  if (!lines.empty()) std::cerr << lines << std::flush;
}

void Log(const std::string& msg) { WriteLog(LogLine(msg)); }

// A spooled result's file name, job-ID-LEASE.pb, and the (job, lease) read back from
// one (nullopt if the name is not of that form).
std::string SpoolFileName(int64_t job, int64_t lease) { return Cat("job-", job, "-", lease, ".pb"); }
std::optional<std::pair<int64_t, int64_t>> SpoolFileIds(std::string_view name) {
  if (!name.starts_with("job-")) return std::nullopt;
  const char* end = name.data() + name.size();
  int64_t job = 0;
  int64_t lease = 0;
  const auto [dash, parsed] = std::from_chars(name.data() + 4, end, job);
  if (parsed != std::errc() || dash == end || *dash != '-') return std::nullopt;
  if (std::from_chars(dash + 1, end, lease).ec != std::errc()) return std::nullopt;
  return std::make_pair(job, lease);
}

double ThreadCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

struct Running {
  int64_t lease_id = 0;
  std::atomic<double> fraction{0.0};
  std::atomic<bool> cancel{false};
};

class Daemon {
 public:
  Daemon(const DaemonOptions& o, const std::atomic<bool>* stop)
      : o_(o), stop_(stop), rng_(std::random_device{}()) {
    stub_ = NewStub();
  }

  // A channel to the coordinator, with no history of failed connections.
  std::unique_ptr<v1::Workers::Stub> NewStub() const {
    grpc::ChannelArguments args;
    args.SetMaxReceiveMessageSize(64 << 20);
    args.SetMaxSendMessageSize(64 << 20);
    args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 20000);
    // gRPC's reconnect backoff grows to two minutes by default: a restarted coordinator
    // would wait that long for its workers and their spooled results. Capped at 3 s
    // (gRPC adds its own jitter).
    args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
    args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
    args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 3000);
    return v1::Workers::NewStub(grpc::CreateCustomChannel(
        o_.coordinator, o_.credentials ? o_.credentials : grpc::InsecureChannelCredentials(), args));
  }

  int Run() {
    std::error_code ec;
    fs::create_directories(o_.spool_dir, ec);
    if (ec) {
      Log(Cat("cannot create spool directory ", o_.spool_dir, ": ", ec.message()));
      return 1;
    }
    if (!Register(/*first=*/true)) return stopping() ? 0 : 1;
    std::thread heartbeat([this] { HeartbeatLoop(); });
    std::thread delivery([this] { DeliveryLoop(); });
    std::thread leaser([this] { LeaserLoop(); });
    std::vector<std::thread> runners;
    runners.reserve(o_.slots);
    for (int i = 0; i < o_.slots; ++i) runners.emplace_back([this] { RunnerLoop(); });
    // The stop flag is set by a signal handler, which can neither notify nor cancel:
    // this thread does both as soon as it sees the flag (woken by the stop pipe, if
    // there is one), so a worker stops in milliseconds.
    while (!stopping()) {
      if (o_.stop_fd >= 0) {
        pollfd p{o_.stop_fd, POLLIN, 0};
        poll(&p, 1, 1000);  // the flag is set before the pipe is written: checked again
      } else {
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
    }
    // The coordinator hears first that this worker is leaving: it then leases it nothing
    // more and ends its parked lease call at once. Cancelling that call instead could lose
    // jobs leased to it in the instant before the cancel (until their leases expired).
    // Only if the coordinator does not answer is the call cancelled.
    const bool told = SayStopping();
    const auto give_up = Clock::now() + std::chrono::milliseconds(told ? 500 : 0);
    while (true) {
      {
        std::lock_guard lock(mu_);
        if (lease_ctx_ == nullptr) break;
        if (Clock::now() >= give_up) {
          lease_ctx_->TryCancel();  // the long poll would hold us
          break;
        }
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    jobs_cv_.notify_all();
    low_cv_.notify_all();
    for (auto& t : runners) t.join();
    leaser.join();
    {
      std::scoped_lock lock(mu_, out_mu_);  // neither waiting thread can miss it
      done_ = true;
    }
    beat_cv_.notify_all();
    out_cv_.notify_all();
    heartbeat.join();
    delivery.join();
    DeliverSpool();  // a last try for anything kept while stopping
    rusage usage{};
    getrusage(RUSAGE_SELF, &usage);
    const int64_t process_ms = 1000 * (usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) +
                               (usage.ru_utime.tv_usec + usage.ru_stime.tv_usec) / 1000;
    Log(Cat("stopped: ran ", jobs_run_, " jobs in ", static_cast<int64_t>(run_ms_), " ms (",
            static_cast<int64_t>(cpu_ms_), " ms of CPU); the process used ", process_ms,
            " ms of CPU; results went in ", result_calls_.load(), " calls"));
    return 0;
  }

 private:
  bool stopping() const { return stop_->load(); }

  std::unique_ptr<grpc::ClientContext> Context(int timeout_ms) {
    auto ctx = std::make_unique<grpc::ClientContext>();
    ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(timeout_ms));
    if (!o_.token.empty()) ctx->AddMetadata("authorization", "Bearer " + o_.token);
    return ctx;
  }

  // Sleeps for an exponential backoff with jitter; returns false if stopping.
  bool Backoff(int attempt) {
    const int base = std::min(10000, 200 << std::min(attempt, 6));
    int ms = 0;
    {
      std::lock_guard lock(mu_);
      ms = std::uniform_int_distribution<int>(base / 2, base)(rng_);
    }
    return Sleep(std::chrono::milliseconds(ms));
  }

  // Sleeps for `d` unless stopping; returns false if stopping.
  bool Sleep(Clock::duration d) {
    const auto until = Clock::now() + d;
    for (auto now = Clock::now(); now < until; now = Clock::now()) {
      if (stopping()) return false;
      std::this_thread::sleep_for(std::min<Clock::duration>(until - now, std::chrono::milliseconds(50)));
    }
    return !stopping();
  }

  // With `first` (nothing else uses the channel yet), the first tries come quickly, each
  // on a new channel (one that failed waits out its reconnect backoff): a worker started
  // beside its coordinator (`tells local`) registers as soon as that listens.
  bool Register(bool first = false) {
    // Quick for a while, not for a number of tries: a call to an address that never
    // answers takes its whole deadline, and its failure must still be told soon.
    const auto quick_until = first ? Clock::now() + kQuickFor : Clock::now();
    for (int slow = 0; !stopping();) {
      v1::RegisterRequest req;
      req.set_name(o_.name);
      req.set_slots(o_.slots);
      req.set_version(std::string(kTrainingVersion));
      v1::RegisterReply reply;
      auto ctx = Context(5000);
      const grpc::Status st = stub_->Register(ctx.get(), req, &reply);
      if (st.ok()) {
        std::lock_guard lock(mu_);
        worker_id_ = reply.worker_id();
        heartbeat_ms_ = std::max(100, reply.heartbeat_ms());
        Log(Cat("registered as ", worker_id_, " with ", o_.coordinator, " (", o_.slots, " slots, heartbeat ",
                heartbeat_ms_, " ms, lease ", reply.lease_ms(), " ms)"));
        return true;
      }
      if (st.error_code() == grpc::StatusCode::UNAUTHENTICATED ||
          st.error_code() == grpc::StatusCode::PERMISSION_DENIED ||
          st.error_code() == grpc::StatusCode::FAILED_PRECONDITION ||
          st.error_code() == grpc::StatusCode::INVALID_ARGUMENT) {
        Log(Cat("coordinator refused registration: ", st.error_message()));
        return false;
      }
      if (Clock::now() < quick_until) {
        if (!Sleep(std::chrono::milliseconds(5))) return false;
        stub_ = NewStub();
        continue;
      }
      if (slow % 10 == 0 && st.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED) {
        Log(Cat("coordinator ", o_.coordinator, " has no room for another worker (", st.error_message(),
                "); retrying"));
      } else if (slow % 10 == 0) {
        Log(Cat("coordinator ", o_.coordinator, " unreachable (", st.error_message(), "); retrying"));
      }
      if (!Backoff(slow++)) return false;
    }
    return false;
  }

  std::string WorkerId() {
    std::lock_guard lock(mu_);
    return worker_id_;
  }

  void Reregister() {
    std::lock_guard reg(register_mu_);
    Register();
  }

  // How many jobs to hold (running or queued): per slot, enough for ~400 ms of work at
  // the jobs' recent pace (more than a result waits for company, kGather, so that the
  // results' calls keep the queue topped up and the leaser need not call on its own), at
  // least 2 (one ahead, so a slot never waits for a lease round trip) and at most 64.
  // Short jobs then come many to a call; long ones are not hoarded while other workers
  // idle (and the coordinator shares out the last jobs of a sweep evenly).
  // REQUIRES: mu_ held.
  int HoldLocked() const {
    int per_slot = 2;
    if (job_ms_ > 0.0) per_slot = std::clamp(static_cast<int>(std::ceil(400.0 / job_ms_)), 2, 64);
    return per_slot * o_.slots;
  }
  // The queue runs low: the leaser asks on its own, without waiting for results to ride
  // on. REQUIRES: mu_ held.
  bool LowLocked() const {
    return static_cast<int>(queue_.size()) + busy_ + asking_ <= std::max(o_.slots, HoldLocked() / 4);
  }
  // How many more jobs to ask for, counted as asked for. REQUIRES: mu_ held.
  int AskLocked() {
    const int want = HoldLocked() - static_cast<int>(queue_.size()) - busy_ - asking_;
    if (want <= 0 || stopping()) return 0;
    asking_ += std::min(want, 64);
    return std::min(want, 64);
  }
  // Takes jobs leased by a Lease or CompleteBatch call into the local queue, or, if the
  // worker is stopping, returns them to be handed back. REQUIRES: mu_ held.
  std::vector<v1::LeasedJob> QueueLocked(google::protobuf::RepeatedPtrField<v1::LeasedJob>* jobs) {
    std::vector<v1::LeasedJob> refused;
    for (auto& job : *jobs) {
      if (stopping()) {  // the leaser has handed back its queue already, or is about to
        refused.push_back(std::move(job));
        continue;
      }
      auto running = std::make_shared<Running>();
      running->lease_id = job.lease_id();
      running_[job.job_id()] = running;
      queue_.push_back(std::move(job));
    }
    held_ = static_cast<int>(queue_.size()) + busy_;
    return refused;
  }

  // Keeps a local queue of leased jobs ahead of the slots (HoldLocked). Results going
  // back top it up (CompleteBatch leases with them); this loop leases on its own only
  // when the queue runs low anyway: at the start, or when results are rare. Queued jobs
  // are heartbeated like running ones.
  void LeaserLoop() {
    NameThisThread("tells-leaser");
    int failures = 0;
    while (!stopping()) {
      int want = 0;
      {
        std::unique_lock lock(mu_);
        // Woken when the queue runs low and when stopping; the timeout is only a safety net.
        low_cv_.wait_for(lock, std::chrono::milliseconds(1000), [&] { return stopping() || LowLocked(); });
        want = AskLocked();
      }
      if (stopping() || want <= 0) {
        std::lock_guard lock(mu_);
        asking_ -= want;
        if (stopping()) break;
        continue;
      }
      v1::LeaseRequest req;
      req.set_worker_id(WorkerId());
      req.set_max_jobs(std::min(want, 64));
      // An idle worker asks again every 5 s (every 0.5 s took ~3 ms of the coordinator's
      // CPU a second per idle worker). A stopping worker is not held by the poll: the
      // coordinator ends it when told (SayStopping), or it is cancelled.
      req.set_wait_ms(5000);
      v1::LeaseReply reply;
      auto ctx = Context(10000);
      {
        std::lock_guard lock(mu_);
        if (stopping()) {
          asking_ -= want;
          break;
        }
        lease_ctx_ = ctx.get();
      }
      grpc::Status st = stub_->Lease(ctx.get(), req, &reply);
      std::vector<v1::LeasedJob> refused;
      {
        std::lock_guard lock(mu_);
        lease_ctx_ = nullptr;
        asking_ -= want;
        if (st.ok()) refused = QueueLocked(reply.mutable_jobs());
      }
      jobs_cv_.notify_all();
      for (const auto& j : refused) Release(j, absl::CancelledError("worker stopping"), true);
      if (!st.ok()) {
        if (st.error_code() == grpc::StatusCode::NOT_FOUND) {
          Reregister();
        } else if (st.error_code() == grpc::StatusCode::UNAUTHENTICATED ||
                   st.error_code() == grpc::StatusCode::PERMISSION_DENIED) {
          Log(Cat("lease refused: ", st.error_message()));
          if (!Backoff(6)) break;
        } else if (!Backoff(failures++)) {
          break;
        }
        continue;
      }
      failures = 0;
    }
    // Hand back whatever was leased but not started.
    std::deque<v1::LeasedJob> left;
    {
      std::lock_guard lock(mu_);
      left.swap(queue_);
      for (const auto& j : left) running_.erase(j.job_id());
      held_ = busy_;
    }
    for (const auto& j : left) Release(j, absl::CancelledError("worker stopping"), true);
  }

  void RunnerLoop() {
    NameThisThread("tells-slot");
    while (true) {
      v1::LeasedJob job;
      {
        std::unique_lock lock(mu_);
        jobs_cv_.wait_for(lock, std::chrono::milliseconds(1000),
                          [&] { return stopping() || !queue_.empty(); });
        if (stopping()) return;
        if (queue_.empty()) continue;
        job = std::move(queue_.front());
        queue_.pop_front();
        ++busy_;
      }
      const auto started = Clock::now();
      const double cpu0 = ThreadCpuMs();
      RunJobLeased(job);
      const double ms = std::chrono::duration<double, std::milli>(Clock::now() - started).count();
      const double cpu = ThreadCpuMs() - cpu0;
      bool idle = false;
      bool low = false;
      {
        std::lock_guard lock(mu_);
        --busy_;
        held_ = static_cast<int>(queue_.size()) + busy_;
        idle = held_ == 0;
        low = LowLocked();
        job_ms_ = job_ms_ > 0.0 ? 0.8 * job_ms_ + 0.2 * ms : ms;
        ++jobs_run_;
        run_ms_ += ms;
        cpu_ms_ += cpu;
      }
      if (low) low_cv_.notify_one();  // only then: a wake-up costs a training slot its core
      if (idle) {                     // nothing more is coming: what is finished goes now
        std::lock_guard lock(out_mu_);
        out_cv_.notify_one();
      }
    }
  }

  void RunJobLeased(const v1::LeasedJob& leased) {
    std::shared_ptr<Running> running;
    {
      std::lock_guard lock(mu_);
      running = running_[leased.job_id()];
      if (!running) running = running_[leased.job_id()] = std::make_shared<Running>();
      running->lease_id = leased.lease_id();
    }
    const AlicePolicy policy = PolicyOf(leased.alice_policy());
    auto spec = ParseJobText(leased.job_json(), Cat("job ", leased.job_id()), ".",
                             leased.has_alice_policy() ? &policy : nullptr);
    absl::StatusOr<v1::Result> result = absl::UnknownError("not run");
    if (!spec.ok()) {
      result = spec.status();
    } else if (spec->key != leased.key()) {
      result =
          absl::InternalError(Cat("job key ", spec->key, " differs from the coordinator's ", leased.key()));
    } else {
      RunControl control{[&](double f) {
        running->fraction.store(f);
        if (running->cancel.load()) return false;
        return !(stopping() && !o_.drain);
      }};
      Log(Cat("job ", leased.job_id(), " started (lease ", leased.lease_id(), ")"));
      result = RunJob(*spec, &control);
    }
    auto stop_running = [&] {
      std::lock_guard lock(mu_);
      running_.erase(leased.job_id());
    };
    if (result.ok()) {
      // The delivery thread sends it while this slot starts the next job. Posted before it
      // stops counting as running, so that every heartbeat lists it as one or the other.
      Post(Outgoing{leased.job_id(), leased.lease_id(), leased.key(), *std::move(result), {}, Clock::now()});
      stop_running();
      return;
    }
    stop_running();
    if (result.status().code() == absl::StatusCode::kCancelled && running->cancel.load()) {
      Log(Cat("job ", leased.job_id(), " cancelled by the coordinator"));
      return;
    }
    const bool hand_back = result.status().code() == absl::StatusCode::kCancelled;
    Release(leased, result.status(), hand_back);
  }

  // Tells the coordinator a job is not coming: failed, or handed back (not a failure).
  void Release(const v1::LeasedJob& leased, const absl::Status& why, bool hand_back) {
    Log(Cat("job ", leased.job_id(),
            hand_back ? " handed back" : " failed: ", hand_back ? "" : std::string(why.message())));
    for (int attempt = 0; attempt < 5; ++attempt) {
      v1::FailRequest req;
      req.set_worker_id(WorkerId());
      req.set_job_id(leased.job_id());
      req.set_lease_id(leased.lease_id());
      req.set_error(std::string(why.message()));
      req.set_hand_back(hand_back);
      v1::FailReply reply;
      auto ctx = Context(5000);
      const grpc::Status st = stub_->Fail(ctx.get(), req, &reply);
      if (st.ok() || st.error_code() != grpc::StatusCode::UNAVAILABLE) return;
      // Not delivered: the lease expires and the job is requeued anyway.
      if (stopping() || !Backoff(attempt)) return;
    }
  }

  // A finished result on its way to the coordinator. It stays in memory until the
  // coordinator has recorded it; only a delivery that fails (coordinator away, or unable
  // to write) puts it in the spool on disk, from which it is delivered later, also after
  // a restart of the worker.
  struct Outgoing {
    int64_t job_id = 0;
    int64_t lease_id = 0;
    std::string key;
    v1::Result result;
    fs::path file;  // its spool file, once it has one
    Clock::time_point finished;
  };

  static constexpr size_t kBatch = 32;             // results per CompleteBatch call
  static constexpr size_t kBatchBytes = 8u << 20;  // and bytes (the coordinator takes 16 MB)
  // How long a finished result may wait for others to share its call (kBatch of them
  // end the wait sooner). Not at the end: a worker with nothing left to run sends at
  // once. At 100 ms, 1,000 jobs of 10 ms on 2 slots went in ~57 calls of ~17; at 300 ms
  // they go in ~32 full ones (README "Speed", session 12).
  static constexpr auto kGather = std::chrono::milliseconds(300);

  void Post(Outgoing o) {
    bool wake = false;
    {
      std::lock_guard lock(out_mu_);
      delivering_.emplace(o.job_id, o.lease_id);
      outbox_.push_back(std::move(o));
      // Wake the delivery thread only when it has a decision to make: the first result
      // starts a gathering period, a full batch ends it.
      wake = outbox_.size() == 1 || outbox_.size() >= kBatch;
    }
    if (wake) out_cv_.notify_one();
  }

  // True when this worker runs nothing and holds no leased job: no result will follow soon.
  bool Idle() const { return held_.load() == 0; }

  void DeliveryLoop() {
    NameThisThread("tells-delivery");
    while (true) {
      std::vector<Outgoing> batch;
      {
        std::unique_lock lock(out_mu_);
        out_cv_.wait_for(lock, std::chrono::seconds(2), [&] { return done_.load() || !outbox_.empty(); });
        if (!outbox_.empty()) {
          out_cv_.wait_until(lock, outbox_.front().finished + kGather,
                             [&] { return done_.load() || outbox_.size() >= kBatch || Idle(); });
          size_t bytes = 0;
          while (!outbox_.empty() && batch.size() < kBatch && bytes < kBatchBytes) {
            bytes += outbox_.front().result.ByteSizeLong();
            batch.push_back(std::move(outbox_.front()));
            outbox_.pop_front();
          }
        } else if (done_) {
          return;
        }
      }
      const int64_t not_recorded = not_recorded_.load();
      const bool reached = batch.empty() || Send(&batch, /*lease=*/true);
      // New results all recorded: the coordinator records again, the spool need not wait.
      if (reached && !batch.empty() && not_recorded_.load() == not_recorded) next_spool_try_ = {};
      if (reached && spool_dirty_.load() && Clock::now() >= next_spool_try_) DeliverSpool();
    }
  }

  static bool KeepFor(grpc::StatusCode code) {
    // Not recorded, but not refused either: the coordinator is away, overloaded, could
    // not write (disk full) or predates CompleteBatch, or we were not let in.
    return code == grpc::StatusCode::UNAVAILABLE || code == grpc::StatusCode::DEADLINE_EXCEEDED ||
           code == grpc::StatusCode::RESOURCE_EXHAUSTED || code == grpc::StatusCode::UNKNOWN ||
           code == grpc::StatusCode::UNIMPLEMENTED || code == grpc::StatusCode::UNAUTHENTICATED ||
           code == grpc::StatusCode::PERMISSION_DENIED;
  }

  // Sends a batch in one CompleteBatch call and settles each result by its outcome: a
  // recorded, duplicate or refused result is done with; one the coordinator did not
  // record for a passing reason is kept (spooled). With `lease`, the call also tops up
  // the local queue of jobs. Returns false if the call did not reach the coordinator.
  bool Send(std::vector<Outgoing>* batch, bool lease) {
    v1::CompleteBatchRequest req;
    req.set_worker_id(WorkerId());
    int asked = 0;
    if (lease) {
      std::lock_guard lock(mu_);
      asked = AskLocked();
    }
    req.set_lease_max_jobs(asked);
    for (auto& o : *batch) {
      auto* r = req.add_results();
      r->set_job_id(o.job_id);
      r->set_lease_id(o.lease_id);
      r->set_key(o.key);
      r->mutable_result()->Swap(&o.result);  // lent to the request, taken back below
    }
    v1::CompleteBatchReply reply;
    auto ctx = Context(20000);
    const grpc::Status st = stub_->CompleteBatch(ctx.get(), req, &reply);
    if (st.ok()) ++result_calls_;
    std::vector<v1::LeasedJob> refused;
    bool low = false;
    {
      std::lock_guard lock(mu_);
      asking_ -= asked;
      if (st.ok()) refused = QueueLocked(reply.mutable_jobs());
      low = asked > 0 && LowLocked();  // fewer came than asked for: the leaser may wait for more
    }
    if (st.ok() && reply.jobs_size() > 0) jobs_cv_.notify_all();
    if (low) low_cv_.notify_one();
    for (const auto& j : refused) Release(j, absl::CancelledError("worker stopping"), true);
    for (int i = 0; i < req.results_size(); ++i)
      (*batch)[i].result.Swap(req.mutable_results(i)->mutable_result());
    if (!st.ok() || reply.outcomes_size() != req.results_size()) {
      const grpc::StatusCode code = st.ok() ? grpc::StatusCode::UNKNOWN : st.error_code();
      if (KeepFor(code)) {
        Log(Cat("delivery of ", batch->size(), " results failed (", st.error_message(), "); kept in ",
                o_.spool_dir));
        for (auto& o : *batch) Keep(std::move(o));
        const bool reached =
            code != grpc::StatusCode::UNAVAILABLE && code != grpc::StatusCode::DEADLINE_EXCEEDED;
        if (reached) not_recorded_ += static_cast<int64_t>(batch->size());
        return reached;
      }
      Log(Cat(batch->size(), " results refused (", st.error_message(), "); dropped"));
      for (auto& o : *batch) Settle(o);
      return true;
    }
    std::string lines;  // one line per result, written together (before anything Keep logs)
    for (int i = 0; i < reply.outcomes_size(); ++i) {
      const v1::CompleteOutcome& out = reply.outcomes(i);
      Outgoing& o = (*batch)[i];
      const auto code = static_cast<grpc::StatusCode>(out.code());
      if (code == grpc::StatusCode::OK) {
        lines += LogLine(
            Cat("job ", o.job_id, out.accepted() ? " delivered" : " was already done: result dropped"));
        Settle(o);
      } else if (KeepFor(code)) {
        WriteLog(lines + LogLine(Cat("job ", o.job_id, ": result not recorded (", out.error(), "); kept")));
        lines.clear();
        ++not_recorded_;
        Keep(std::move(o));
      } else {
        lines += LogLine(Cat("job ", o.job_id, ": result refused (", out.error(), "); dropped"));
        Settle(o);
      }
    }
    WriteLog(lines);
    return true;
  }

  // Puts an undelivered result in the spool (temporary name, then rename). If even that
  // fails (disk full), it waits in memory for the next try.
  void Keep(Outgoing o) {
    if (o.file.empty()) {
      const fs::path file = fs::path(o_.spool_dir) / SpoolFileName(o.job_id, o.lease_id);
      v1::CompletedJob spooled;
      spooled.set_job_id(o.job_id);
      spooled.set_lease_id(o.lease_id);
      spooled.set_key(o.key);
      *spooled.mutable_result() = o.result;
      if (!WriteFileAtomically(file, spooled.SerializeAsString()).ok()) {
        Log(Cat("cannot write ", file.string(), " (disk full?); keeping the result in memory"));
        std::lock_guard lock(out_mu_);
        stranded_.push_back(std::move(o));
        spool_dirty_ = true;
        return;
      }
      o.file = file;
    }
    spool_dirty_ = true;
  }

  // Done with a result: recorded, or refused for good.
  void Settle(const Outgoing& o) {
    {
      std::lock_guard lock(out_mu_);
      delivering_.erase({o.job_id, o.lease_id});
    }
    if (o.file.empty()) return;
    std::error_code ec;
    fs::remove(o.file, ec);
  }

  // Reads a spooled result back. Returns false when there is nothing to deliver (gone,
  // or unreadable and dropped).
  bool ReadSpooled(const fs::path& file, Outgoing* o) {
    auto read = ReadFile(file);
    if (!read.ok()) return false;
    v1::CompletedJob spooled;
    if (file.extension() != ".pb" || !spooled.ParseFromString(*read)) {
      Log(Cat("dropping unreadable spool file ", file.string()));
      std::error_code ec;
      fs::remove(file, ec);
      // Its result (named in the file's name) is no longer on its way: the heartbeats stop
      // listing its job, and the coordinator runs it again.
      if (const auto ids = SpoolFileIds(file.filename().string())) {
        std::lock_guard lock(out_mu_);
        delivering_.erase(*ids);
      }
      return false;
    }
    o->job_id = spooled.job_id();
    o->lease_id = spooled.lease_id();
    o->key = spooled.key();
    o->result = std::move(*spooled.mutable_result());
    o->file = file;
    return true;
  }

  // Delivers everything in the spool (and any result that could not be written to it), a
  // batch at a time, until done or the coordinator is away.
  void DeliverSpool() {
    spool_dirty_ = false;
    const int64_t not_recorded = not_recorded_.load();
    std::vector<Outgoing> pending;
    {
      std::lock_guard lock(out_mu_);
      pending.swap(stranded_);
    }
    std::error_code ec;
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(o_.spool_dir, ec)) {
      // .json: a result an older worker spooled, which cannot be read now; it is dropped
      // and its job runs again.
      if (e.path().extension() == ".pb" || e.path().extension() == ".json") files.push_back(e.path());
    }
    size_t next_file = 0;
    while (!pending.empty() || next_file < files.size()) {
      std::vector<Outgoing> batch;
      size_t bytes = 0;
      while (batch.size() < kBatch && bytes < kBatchBytes && !pending.empty()) {
        bytes += pending.back().result.ByteSizeLong();
        batch.push_back(std::move(pending.back()));
        pending.pop_back();
      }
      while (batch.size() < kBatch && bytes < kBatchBytes && next_file < files.size()) {
        Outgoing o;
        if (ReadSpooled(files[next_file++], &o)) {
          bytes += o.result.ByteSizeLong();
          batch.push_back(std::move(o));
        }
      }
      if (batch.empty()) continue;
      if (!Send(&batch, /*lease=*/false)) {  // away: all of it waits for the next try
        spool_dirty_ = true;
        std::lock_guard lock(out_mu_);
        for (auto& o : pending) stranded_.push_back(std::move(o));
        return;
      }
    }
    // A coordinator that is there but does not record results (its disk is full, say)
    // is not sent the whole spool again with every new result: the next pass waits 1 s,
    // then 2, 4, up to 16 s while the refusals go on, and none once one passes clean.
    if (not_recorded_.load() > not_recorded) {
      spool_pause_ms_ = std::clamp(2 * spool_pause_ms_, 1000, 16000);
      next_spool_try_ = Clock::now() + std::chrono::milliseconds(spool_pause_ms_);
    } else {
      spool_pause_ms_ = 0;
      next_spool_try_ = Clock::time_point{};
    }
  }

  // A heartbeat: the jobs held (running or queued) and their progress.
  v1::HeartbeatRequest HeartbeatRequest() {
    v1::HeartbeatRequest req;
    req.set_worker_id(WorkerId());
    {
      std::lock_guard lock(mu_);
      for (const auto& [id, r] : running_) {
        auto* p = req.add_running();
        p->set_job_id(id);
        p->set_lease_id(r->lease_id);
        p->set_fraction(r->fraction.load());
      }
    }
    // Read after the running jobs: a job leaves running_ only once it is in delivering_.
    std::lock_guard lock(out_mu_);
    int64_t last = 0;  // a job with two results on their way (two leases) is listed once
    for (const auto& [id, lease] : delivering_) {
      if (id != last) req.add_delivering(id);
      last = id;
    }
    req.set_holds_all(true);
    return req;
  }

  // A heartbeat saying the worker is stopping. Returns whether the coordinator heard it.
  bool SayStopping() {
    v1::HeartbeatRequest req = HeartbeatRequest();
    req.set_stopping(true);
    v1::HeartbeatReply reply;
    auto ctx = Context(1000);
    return stub_->Heartbeat(ctx.get(), req, &reply).ok();
  }

  void HeartbeatLoop() {
    NameThisThread("tells-heartbeat");
    while (!done_) {
      int interval = 0;
      {
        std::unique_lock lock(mu_);
        interval = heartbeat_ms_;
        beat_cv_.wait_for(lock, std::chrono::milliseconds(interval), [&] { return done_.load(); });
        if (done_) return;
      }
      v1::HeartbeatRequest req = HeartbeatRequest();
      v1::HeartbeatReply reply;
      auto ctx = Context(std::max(1000, interval));
      const grpc::Status st = stub_->Heartbeat(ctx.get(), req, &reply);
      if (!st.ok()) continue;
      if (!o_.health_file.empty()) std::ofstream(o_.health_file, std::ios::trunc) << WorkerId() << "\n";
      if (reply.reregister()) {
        Log("coordinator does not know this worker: registering again");
        Reregister();
      }
      std::lock_guard lock(mu_);
      for (int64_t id : reply.cancel()) {
        auto it = running_.find(id);
        if (it != running_.end()) it->second->cancel.store(true);
      }
    }
  }

  DaemonOptions o_;
  const std::atomic<bool>* stop_;
  // How long the first registration tries every 5 ms: about a starting coordinator's time.
  static constexpr auto kQuickFor = std::chrono::milliseconds(500);
  std::unique_ptr<v1::Workers::Stub> stub_;
  std::mutex mu_;
  std::mutex register_mu_;
  std::mutex out_mu_;  // outbox_, stranded_, delivering_
  std::condition_variable out_cv_;
  std::condition_variable jobs_cv_;  // for runners: jobs queued, or stopping
  std::condition_variable low_cv_;   // for the leaser: the queue runs low, or stopping
  std::condition_variable beat_cv_;  // for the heartbeat: done
  std::mt19937 rng_;                 // jitter only; never used for training
  std::string worker_id_;
  int heartbeat_ms_ = 1000;
  std::map<int64_t, std::shared_ptr<Running>> running_;
  std::deque<Outgoing> outbox_;     // finished, not yet sent (guarded by out_mu_)
  std::vector<Outgoing> stranded_;  // not delivered and not spooled (guarded by out_mu_)
  // (job, lease) of the results posted and not settled (out_mu_): a job run twice (its
  // first lease lost) has both results here until each is settled.
  std::set<std::pair<int64_t, int64_t>> delivering_;
  std::atomic<bool> spool_dirty_{true};  // the spool may hold results: try it (at start: from a previous run)
  std::atomic<int64_t> not_recorded_{0};  // results a reachable coordinator did not record
  // When the delivery thread next passes over the spool, and the pause it waited last
  // (the delivery thread's, and the last pass's once it has stopped).
  Clock::time_point next_spool_try_{};
  int spool_pause_ms_ = 0;
  std::atomic<int> held_{0};                  // queue_.size() + busy_, for Idle()
  std::deque<v1::LeasedJob> queue_;           // leased, not started (guarded by mu_)
  grpc::ClientContext* lease_ctx_ = nullptr;  // the lease call in flight (guarded by mu_)
  int busy_ = 0;                              // slots running a job (guarded by mu_)
  int asking_ = 0;                            // jobs asked for by lease requests in flight (guarded by mu_)
  int64_t jobs_run_ = 0;                      // guarded by mu_, as is run_ms_
  double run_ms_ = 0.0;
  double cpu_ms_ = 0.0;
  double job_ms_ = 0.0;                   // moving average of job run times, 0 until one ran (guarded by mu_)
  std::atomic<int64_t> result_calls_{0};  // CompleteBatch calls answered
  std::atomic<bool> done_{false};
};

}  // namespace

int RunDaemon(const DaemonOptions& options, const std::atomic<bool>* stop) {
  return Daemon(options, stop).Run();
}

}  // namespace tells
