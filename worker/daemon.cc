#include "worker/daemon.h"

#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <random>
#include <thread>
#include <vector>

#include "nlohmann/json.hpp"
#include "tells/v1/tells.grpc.pb.h"
#include "worker/job/job.h"
#include "worker/train/strings.h"

namespace tells {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

void Log(const std::string& msg) {
  const auto now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%d %H:%M:%S", std::localtime(&now));
  std::cerr << buf << " tells-worker " << msg << std::endl;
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
    grpc::ChannelArguments args;
    args.SetMaxReceiveMessageSize(64 << 20);
    args.SetMaxSendMessageSize(64 << 20);
    args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 20000);
    stub_ = v1::Workers::NewStub(grpc::CreateCustomChannel(
        o.coordinator, o.credentials ? o.credentials : grpc::InsecureChannelCredentials(), args));
  }

  int Run() {
    std::error_code ec;
    fs::create_directories(o_.spool_dir, ec);
    if (ec) {
      Log(Cat("cannot create spool directory ", o_.spool_dir, ": ", ec.message()));
      return 1;
    }
    if (!Register()) return stopping() ? 0 : 1;
    std::thread heartbeat([this] { HeartbeatLoop(); });
    std::thread delivery([this] { DeliveryLoop(); });
    std::thread leaser([this] { LeaserLoop(); });
    std::vector<std::thread> runners;
    runners.reserve(o_.slots);
    for (int i = 0; i < o_.slots; ++i) runners.emplace_back([this] { RunnerLoop(); });
    // The stop flag is set by a signal handler, which can neither notify nor cancel:
    // this thread does both as soon as it sees the flag, so a worker stops in milliseconds.
    while (!stopping()) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    {
      std::lock_guard lock(mu_);
      if (lease_ctx_ != nullptr) lease_ctx_->TryCancel();  // the long poll would hold us
    }
    cv_.notify_all();
    for (auto& t : runners) t.join();
    cv_.notify_all();
    leaser.join();
    done_ = true;
    cv_.notify_all();
    heartbeat.join();
    delivery.join();
    DeliverSpool();  // a last try for anything finished while stopping
    Log("stopped");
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
    const auto until = Clock::now() + std::chrono::milliseconds(ms);
    while (Clock::now() < until) {
      if (stopping()) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return true;
  }

  bool Register() {
    for (int attempt = 0; !stopping(); ++attempt) {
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
      if (attempt % 10 == 0)
        Log(Cat("coordinator ", o_.coordinator, " unreachable (", st.error_message(), "); retrying"));
      if (!Backoff(attempt)) return false;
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

  // How many jobs to hold (running or queued): per slot, enough for ~50 ms of work at
  // the jobs' recent pace, at least 2 (one ahead, so a slot never waits for a lease
  // round trip) and at most 16. Short jobs then come several to a lease call; long ones
  // are not hoarded while other workers idle. REQUIRES: mu_ held.
  int HoldLocked() const {
    int per_slot = 2;
    if (job_ms_ > 0.0) per_slot = std::clamp(static_cast<int>(std::ceil(50.0 / job_ms_)), 2, 16);
    return per_slot * o_.slots;
  }

  // Keeps a local queue of leased jobs ahead of the slots (HoldLocked), refilled in
  // batches of half of it. Queued jobs are heartbeated like running ones.
  void LeaserLoop() {
    int failures = 0;
    while (!stopping()) {
      int want = 0;
      {
        std::unique_lock lock(mu_);
        auto held = [&] { return static_cast<int>(queue_.size()) + busy_; };
        cv_.wait_for(lock, std::chrono::milliseconds(200), [&] {
          const int hold = HoldLocked();
          return stopping() || held() <= hold - std::max(1, hold / 2);
        });
        want = HoldLocked() - held();
      }
      if (stopping()) break;
      if (want <= 0) continue;
      v1::LeaseRequest req;
      req.set_worker_id(WorkerId());
      req.set_max_jobs(std::min(want, 64));
      req.set_wait_ms(500);  // short, so that a stopping worker is not held by a long poll
      v1::LeaseReply reply;
      auto ctx = Context(10000);
      {
        std::lock_guard lock(mu_);
        if (stopping()) break;
        lease_ctx_ = ctx.get();
      }
      const grpc::Status st = stub_->Lease(ctx.get(), req, &reply);
      {
        std::lock_guard lock(mu_);
        lease_ctx_ = nullptr;
      }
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
      std::lock_guard lock(mu_);
      for (const auto& job : reply.jobs()) {
        auto running = std::make_shared<Running>();
        running->lease_id = job.lease_id();
        running_[job.job_id()] = running;
        queue_.push_back(job);
      }
      cv_.notify_all();
    }
    // Hand back whatever was leased but not started.
    std::deque<v1::LeasedJob> left;
    {
      std::lock_guard lock(mu_);
      left.swap(queue_);
      for (const auto& j : left) running_.erase(j.job_id());
    }
    for (const auto& j : left) Release(j, absl::CancelledError("worker stopping"), true);
  }

  void RunnerLoop() {
    while (true) {
      v1::LeasedJob job;
      {
        std::unique_lock lock(mu_);
        cv_.wait_for(lock, std::chrono::milliseconds(200), [&] { return stopping() || !queue_.empty(); });
        if (stopping()) return;
        if (queue_.empty()) continue;
        job = std::move(queue_.front());
        queue_.pop_front();
        ++busy_;
      }
      const auto started = Clock::now();
      RunJobLeased(job);
      const double ms = std::chrono::duration<double, std::milli>(Clock::now() - started).count();
      {
        std::lock_guard lock(mu_);
        --busy_;
        job_ms_ = job_ms_ > 0.0 ? 0.8 * job_ms_ + 0.2 * ms : ms;
      }
      cv_.notify_all();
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
    auto spec = ParseJobText(leased.job_json(), Cat("job ", leased.job_id()), ".");
    absl::StatusOr<std::string> result = absl::UnknownError("not run");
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
    {
      std::lock_guard lock(mu_);
      running_.erase(leased.job_id());
    }
    if (result.ok()) {
      Spool(leased, *result);  // not under deliver_mu_: a slot never waits for a delivery
      {
        std::lock_guard lock(mu_);
        deliver_now_ = true;
      }
      cv_.notify_all();  // the delivery thread sends it while this slot starts the next job
      return;
    }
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

  // Writes the result to the spool (temporary name, then rename) and returns its path.
  fs::path Spool(const v1::LeasedJob& leased, const std::string& result) {
    fs::path file = fs::path(o_.spool_dir) / Cat("job-", leased.job_id(), "-", leased.lease_id(), ".json");
    json meta = {{"job_id", leased.job_id()}, {"lease_id", leased.lease_id()}, {"key", leased.key()}};
    {
      std::ofstream out(file.string() + ".tmp", std::ios::binary | std::ios::trunc);
      out << meta.dump() << "\n" << result;
      out.flush();
      if (!out) Log(Cat("cannot write ", file.string(), ".tmp (disk full?); delivering from memory"));
    }
    std::error_code ec;
    fs::rename(file.string() + ".tmp", file, ec);
    if (ec) {
      // Keep it in memory: deliver now, once.
      std::lock_guard lock(memory_mu_);
      pending_memory_[file.string()] = meta.dump() + "\n" + result;
    }
    return file;
  }

  // One spooled result read back for delivery.
  struct Delivery {
    fs::path file;
    v1::CompleteRequest req;
    v1::CompleteReply reply;
    std::unique_ptr<grpc::ClientContext> ctx;
  };

  // Reads a spooled result (or its in-memory copy). Returns false when there is nothing
  // to deliver (gone, or unreadable and dropped).
  bool ReadSpooled(const fs::path& file, Delivery* d) {
    std::string text;
    if (!ReadWholeFile(file.string(), &text)) {
      std::lock_guard lock(memory_mu_);
      auto it = pending_memory_.find(file.string());
      if (it == pending_memory_.end()) return false;
      text = it->second;
    }
    const auto nl = text.find('\n');
    const json meta = json::parse(text.substr(0, nl), nullptr, false);
    if (nl == std::string::npos || meta.is_discarded()) {
      Log(Cat("dropping unreadable spool file ", file.string()));
      Settle(file);
      return false;
    }
    d->file = file;
    d->req.set_worker_id(WorkerId());
    d->req.set_job_id(meta.value("job_id", int64_t{0}));
    d->req.set_lease_id(meta.value("lease_id", int64_t{0}));
    d->req.set_key(meta.value("key", ""));
    d->req.set_result_json(text.substr(nl + 1));
    d->ctx = Context(20000);
    return true;
  }

  void Settle(const fs::path& file) {
    std::error_code ec;
    fs::remove(file, ec);
    std::lock_guard lock(memory_mu_);
    pending_memory_.erase(file.string());
  }

  // What a delivery's answer means for its file. Returns false if the coordinator is
  // away (the file is kept and delivered later).
  bool Delivered(const Delivery& d, const grpc::Status& st) {
    if (st.error_code() == grpc::StatusCode::UNAVAILABLE ||
        st.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED ||
        st.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED ||
        st.error_code() == grpc::StatusCode::UNKNOWN) {
      return false;
    }
    if (st.ok()) {
      Log(Cat("job ", d.req.job_id(),
              d.reply.accepted() ? " delivered" : " was already done: result dropped"));
    } else {
      Log(Cat("job ", d.req.job_id(), ": result refused (", st.error_message(), "); dropped"));
    }
    Settle(d.file);
    return true;
  }

  // Delivers everything spooled, up to kInFlight results at a time: the coordinator
  // commits results in groups, so one worker's backlog goes in one or two commits
  // instead of one round trip each.
  void DeliverSpool() {
    constexpr int kInFlight = 16;
    std::error_code ec;
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(o_.spool_dir, ec)) {
      if (e.path().extension() == ".json") files.push_back(e.path());
    }
    {
      std::lock_guard lock(memory_mu_);  // results that could not be written to the spool
      for (const auto& [name, text] : pending_memory_) files.emplace_back(name);
    }
    std::lock_guard deliver(deliver_mu_);
    std::mutex m;
    std::condition_variable cv;
    int in_flight = 0;
    bool away = false;
    std::deque<Delivery> calls;  // stable addresses while their calls run
    for (const auto& f : files) {
      {
        std::unique_lock lock(m);
        cv.wait(lock, [&] { return in_flight < kInFlight; });
        if (away) break;  // coordinator away: try again later
      }
      Delivery& d = calls.emplace_back();
      if (!ReadSpooled(f, &d)) continue;
      {
        std::lock_guard lock(m);
        ++in_flight;
      }
      stub_->async()->Complete(d.ctx.get(), &d.req, &d.reply, [&, dp = &d](const grpc::Status& st) {
        const bool ok = Delivered(*dp, st);
        std::lock_guard lock(m);
        if (!ok) away = true;
        --in_flight;
        cv.notify_all();
      });
    }
    std::unique_lock lock(m);
    cv.wait(lock, [&] { return in_flight == 0; });
  }

  void DeliveryLoop() {
    while (!done_) {
      DeliverSpool();
      std::unique_lock lock(mu_);
      cv_.wait_for(lock, std::chrono::seconds(2), [&] { return done_.load() || deliver_now_; });
      deliver_now_ = false;
    }
  }

  void HeartbeatLoop() {
    while (!done_) {
      int interval = 0;
      {
        std::unique_lock lock(mu_);
        interval = heartbeat_ms_;
        cv_.wait_for(lock, std::chrono::milliseconds(interval), [&] { return done_.load(); });
        if (done_) return;
      }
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
  std::unique_ptr<v1::Workers::Stub> stub_;
  std::mutex mu_;
  std::mutex register_mu_;
  std::mutex deliver_mu_;  // one delivery at a time
  std::mutex memory_mu_;   // pending_memory_
  std::condition_variable cv_;
  std::mt19937 rng_;  // jitter only; never used for training
  std::string worker_id_;
  int heartbeat_ms_ = 1000;
  std::map<int64_t, std::shared_ptr<Running>> running_;
  std::map<std::string, std::string> pending_memory_;
  std::deque<v1::LeasedJob> queue_;           // leased, not started (guarded by mu_)
  grpc::ClientContext* lease_ctx_ = nullptr;  // the lease call in flight (guarded by mu_)
  int busy_ = 0;                              // slots running a job (guarded by mu_)
  double job_ms_ = 0.0;       // moving average of job run times, 0 until one ran (guarded by mu_)
  bool deliver_now_ = false;  // a result is in the spool (guarded by mu_)
  std::atomic<bool> done_{false};
};

}  // namespace

int RunDaemon(const DaemonOptions& options, const std::atomic<bool>* stop) {
  return Daemon(options, stop).Run();
}

}  // namespace tells
