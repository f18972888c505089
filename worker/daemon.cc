// The worker daemon (daemon.h): its threads and how they stop. What they work with is
// elsewhere: the coordinator's calls (coordinator_link.h), the jobs held
// (job_queue.h), the results on their way (delivery.h) and the spool (spool.h).
#include "worker/daemon.h"

#include <poll.h>
#include <sys/resource.h>
#include <time.h>

#include <fstream>
#include <thread>
#include <vector>

#include "common/base/process.h"
#include "common/base/strings.h"
#include "worker/coordinator_link.h"
#include "worker/delivery.h"
#include "worker/job/run.h"
#include "worker/job_queue.h"
#include "worker/worker_log.h"

namespace tells {
namespace {

double ThreadCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

class Daemon final : public ResultSender {
 public:
  Daemon(const DaemonOptions& o, const std::atomic<bool>* stop)
      : o_(o),
        stop_(stop),
        spool_(o.spool_dir),
        link_(o, stop, &spool_),
        queue_(o.slots),
        delivery_(this, &spool_, &clock_, [this] { return queue_.Idle(); }) {}

  int Run();
  Reply Send(google::protobuf::RepeatedPtrField<v1::CompletedJob>* results, bool lease) override;

 private:
  bool stopping() const { return stop_->load(); }
  void WaitForStop() const;
  void EndLeaseCall();
  void LeaserLoop();
  void RunnerLoop();
  void RunLeased(const v1::LeasedJob& job, const std::shared_ptr<HeldJob>& held);
  void HeartbeatLoop();
  v1::HeartbeatRequest HeartbeatRequest();
  bool SayStopping();
  void HandBack(const std::vector<v1::LeasedJob>& jobs);
  void LogStopped();

  const DaemonOptions o_;
  const std::atomic<bool>* const stop_;
  SteadyClock clock_;
  Spool spool_;
  CoordinatorLink link_;
  JobQueue queue_;
  Delivery delivery_;
  absl::Mutex mu_;
  grpc::ClientContext* lease_ctx_ ABSL_GUARDED_BY(mu_) = nullptr;  // the lease call in flight
  bool done_ ABSL_GUARDED_BY(mu_) = false;                         // the heartbeats stop
  int64_t jobs_run_ ABSL_GUARDED_BY(mu_) = 0;
  double run_ms_ ABSL_GUARDED_BY(mu_) = 0.0;
  double cpu_ms_ ABSL_GUARDED_BY(mu_) = 0.0;
};

int Daemon::Run() {
  if (auto st = spool_.Open(); !st.ok()) {
    Log(std::string(st.message()));
    return 1;
  }
  if (!link_.Register(/*first=*/true)) return stopping() ? 0 : 1;
  std::thread heartbeat([this] { HeartbeatLoop(); });
  std::thread delivery([this] { delivery_.Run(); });
  std::thread leaser([this] { LeaserLoop(); });
  std::vector<std::thread> runners;
  runners.reserve(o_.slots);
  for (int i = 0; i < o_.slots; ++i) runners.emplace_back([this] { RunnerLoop(); });
  WaitForStop();
  // Slots take no more jobs; the queued ones go back. The coordinator hears that this
  // worker is leaving first thing after: it leases it nothing more and ends its parked
  // lease call at once (cancelling that call instead could lose jobs leased to it in the
  // instant before the cancel, until their leases expired).
  const std::vector<v1::LeasedJob> left = queue_.Close();
  EndLeaseCall();
  HandBack(left);
  for (auto& t : runners) t.join();
  leaser.join();
  {
    absl::MutexLock lock(&mu_);
    done_ = true;
  }
  delivery_.Stop();
  heartbeat.join();
  delivery.join();
  delivery_.DeliverSpool();  // a last try for anything kept while stopping
  LogStopped();
  return 0;
}

// The stop flag is set by a signal handler, which can neither notify nor cancel: this
// thread does both as soon as it sees the flag (woken by the stop pipe, if there is one),
// so a worker stops in milliseconds.
void Daemon::WaitForStop() const {
  while (!stopping()) {
    if (o_.stop_fd >= 0) {
      pollfd p{o_.stop_fd, POLLIN, 0};
      poll(&p, 1, 1000);  // the flag is set before the pipe is written: checked again
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }
}

// The lease call in flight ends once the coordinator hears the worker is stopping; only
// if it does not answer is the call cancelled.
void Daemon::EndLeaseCall() {
  const bool told = SayStopping();
  const auto give_up = clock_.Now() + std::chrono::milliseconds(told ? 500 : 0);
  while (true) {
    {
      absl::MutexLock lock(&mu_);
      if (lease_ctx_ == nullptr) return;
      if (clock_.Now() >= give_up) {
        lease_ctx_->TryCancel();  // the long poll would hold us
        return;
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
}

void Daemon::HandBack(const std::vector<v1::LeasedJob>& jobs) {
  for (const auto& j : jobs) link_.Release(j, absl::CancelledError("worker stopping"), /*hand_back=*/true);
}

void Daemon::LogStopped() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  const int64_t process_ms = 1000 * (usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) +
                             (usage.ru_utime.tv_usec + usage.ru_stime.tv_usec) / 1000;
  absl::MutexLock lock(&mu_);
  Log(Cat("stopped: ran ", jobs_run_, " jobs in ", static_cast<int64_t>(run_ms_), " ms (",
          static_cast<int64_t>(cpu_ms_), " ms of CPU); the process used ", process_ms,
          " ms of CPU; results went in ", delivery_.calls(), " calls"));
}

// Keeps the queue ahead of the slots. Results going back top it up (CompleteBatch leases
// with them); this asks on its own only when the queue runs low anyway: at the start, or
// when results are rare.
void Daemon::LeaserLoop() {
  NameThisThread("tells-leaser");
  int failures = 0;
  while (!stopping()) {
    queue_.WaitLow(absl::Seconds(1));  // woken when the queue runs low; the timeout is only a safety net
    const int want = queue_.Ask();
    if (want <= 0) continue;
    v1::LeaseRequest req;
    link_.Name(&req);
    req.set_max_jobs(want);
    // An idle worker asks again every 5 s. A stopping worker is not held by the poll: the
    // coordinator ends it when told (SayStopping), or it is cancelled.
    req.set_wait_ms(5000);
    v1::LeaseReply reply;
    auto ctx = link_.Context(10000);
    {
      absl::MutexLock lock(&mu_);
      if (stopping()) {
        queue_.Answered(want);
        break;
      }
      lease_ctx_ = ctx.get();
    }
    const grpc::Status st = link_.stub().Lease(ctx.get(), req, &reply);
    {
      absl::MutexLock lock(&mu_);
      lease_ctx_ = nullptr;
    }
    queue_.Answered(want);
    if (st.ok()) {
      HandBack(queue_.Add(reply.mutable_jobs()));  // jobs that come after the stop go back
      failures = 0;
    } else if (st.error_code() == grpc::StatusCode::NOT_FOUND) {
      link_.Reregister();
    } else if (st.error_code() == grpc::StatusCode::UNAUTHENTICATED ||
               st.error_code() == grpc::StatusCode::PERMISSION_DENIED) {
      Log(Cat("lease refused: ", st.error_message()));
      if (!link_.Backoff(6)) break;
    } else if (!link_.Backoff(failures++)) {
      break;
    }
  }
}

void Daemon::RunnerLoop() {
  NameThisThread("tells-slot");
  while (!queue_.closed()) {
    auto next = queue_.Take(absl::Seconds(1));
    if (!next) continue;
    const auto started = clock_.Now();
    const double cpu0 = ThreadCpuMs();
    RunLeased(next->first, next->second);
    const double ms = std::chrono::duration<double, std::milli>(clock_.Now() - started).count();
    const bool idle = queue_.Ran(ms);
    {
      absl::MutexLock lock(&mu_);
      ++jobs_run_;
      run_ms_ += ms;
      cpu_ms_ += ThreadCpuMs() - cpu0;
    }
    if (idle) delivery_.Wake();  // nothing more is coming: what is finished goes now
  }
}

void Daemon::RunLeased(const v1::LeasedJob& leased, const std::shared_ptr<HeldJob>& held) {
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
      held->fraction.store(f);
      if (held->cancel.load()) return false;
      return !(stopping() && !o_.drain);
    }};
    Log(Cat("job ", leased.job_id(), " started (lease ", leased.lease_id(), ")"));
    result = RunJob(*spec, &control);
  }
  if (result.ok()) {
    v1::CompletedJob done;
    done.set_job_id(leased.job_id());
    done.set_lease_id(leased.lease_id());
    done.set_key(leased.key());
    *done.mutable_result() = *std::move(result);
    // Posted before it stops counting as held, so that every heartbeat lists it as one or
    // the other.
    delivery_.Post(std::move(done));
    queue_.Release(leased.job_id());
    return;
  }
  queue_.Release(leased.job_id());
  if (result.status().code() == absl::StatusCode::kCancelled && held->cancel.load()) {
    Log(Cat("job ", leased.job_id(), " cancelled by the coordinator"));
    return;
  }
  link_.Release(leased, result.status(),
                /*hand_back=*/result.status().code() == absl::StatusCode::kCancelled);
}

ResultSender::Reply Daemon::Send(google::protobuf::RepeatedPtrField<v1::CompletedJob>* results, bool lease) {
  v1::CompleteBatchRequest req;
  link_.Name(&req);
  const int asked = lease ? queue_.Ask() : 0;
  req.set_lease_max_jobs(asked);
  req.mutable_results()->Swap(results);  // lent to the request, given back below
  v1::CompleteBatchReply reply;
  Reply out;
  out.status = link_.stub().CompleteBatch(link_.Context(20000).get(), req, &reply);
  results->Swap(req.mutable_results());
  queue_.Answered(asked);
  if (!out.status.ok()) return out;
  HandBack(queue_.Add(reply.mutable_jobs()));
  out.outcomes.assign(reply.outcomes().begin(), reply.outcomes().end());
  return out;
}

// A heartbeat: every job held (queued or running) with its progress, and those whose
// results are on their way (read after: a job stops being held only once it is posted).
v1::HeartbeatRequest Daemon::HeartbeatRequest() {
  v1::HeartbeatRequest req;
  link_.Name(&req);
  for (auto& p : queue_.Held()) *req.add_running() = std::move(p);
  for (int64_t id : delivery_.Delivering()) req.add_delivering(id);
  req.set_holds_all(true);
  return req;
}

// A heartbeat saying the worker is stopping. Returns whether the coordinator heard it.
bool Daemon::SayStopping() {
  v1::HeartbeatRequest req = HeartbeatRequest();
  req.set_stopping(true);
  v1::HeartbeatReply reply;
  return link_.stub().Heartbeat(link_.Context(1000).get(), req, &reply).ok();
}

void Daemon::HeartbeatLoop() {
  NameThisThread("tells-heartbeat");
  while (true) {
    const int interval = link_.heartbeat_ms();
    {
      absl::MutexLock lock(&mu_);
      auto done = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return done_; };
      if (mu_.AwaitWithTimeout(absl::Condition(&done), absl::Milliseconds(interval))) return;
    }
    v1::HeartbeatRequest req = HeartbeatRequest();
    v1::HeartbeatReply reply;
    const grpc::Status st =
        link_.stub().Heartbeat(link_.Context(std::max(1000, interval)).get(), req, &reply);
    if (!st.ok()) continue;
    if (!o_.health_file.empty()) std::ofstream(o_.health_file, std::ios::trunc) << link_.worker_id() << "\n";
    if (reply.reregister()) {
      Log("coordinator does not know this worker: registering again");
      link_.Reregister();
    }
    for (int64_t id : reply.cancel()) queue_.Cancel(id);
  }
}

}  // namespace

int RunDaemon(const DaemonOptions& options, const std::atomic<bool>* stop) {
  return Daemon(options, stop).Run();
}

}  // namespace tells
