#include "worker/coordinator_link.h"

#include <algorithm>
#include <thread>
#include <tuple>

#include "common/base/strings.h"
#include "common/base/version.h"
#include "worker/worker_log.h"

namespace tells {
namespace {

using Steady = std::chrono::steady_clock;

// How long the first registration tries every 5 ms: about a starting coordinator's time.
constexpr auto kQuickFor = std::chrono::milliseconds(500);

bool RefusedForGood(grpc::StatusCode code) {
  return code == grpc::StatusCode::UNAUTHENTICATED || code == grpc::StatusCode::PERMISSION_DENIED ||
         code == grpc::StatusCode::FAILED_PRECONDITION || code == grpc::StatusCode::INVALID_ARGUMENT;
}

}  // namespace

CoordinatorLink::CoordinatorLink(const DaemonOptions& options, const std::atomic<bool>* stop,
                                 const Spool* spool)
    : options_(options), stop_(stop), spool_(spool), stub_(NewStub()), rng_(std::random_device{}()) {}

std::unique_ptr<v1::Workers::Stub> CoordinatorLink::NewStub() const {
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
      options_.coordinator, options_.credentials ? options_.credentials : grpc::InsecureChannelCredentials(),
      args));
}

std::unique_ptr<grpc::ClientContext> CoordinatorLink::Context(int timeout_ms) const {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(timeout_ms));
  if (!options_.token.empty()) ctx->AddMetadata("authorization", "Bearer " + options_.token);
  return ctx;
}

bool CoordinatorLink::Sleep(std::chrono::milliseconds d) {
  const auto until = Steady::now() + d;
  for (auto now = Steady::now(); now < until; now = Steady::now()) {
    if (stopping()) return false;
    std::this_thread::sleep_for(std::min<Steady::duration>(until - now, std::chrono::milliseconds(50)));
  }
  return !stopping();
}

bool CoordinatorLink::Backoff(int attempt) {
  const int base = std::min(10000, 200 << std::min(attempt, 6));
  int ms = 0;
  {
    absl::MutexLock lock(&mu_);
    ms = std::uniform_int_distribution<int>(base / 2, base)(rng_);
  }
  return Sleep(std::chrono::milliseconds(ms));
}

std::string CoordinatorLink::worker_id() const {
  absl::MutexLock lock(&mu_);
  return worker_id_;
}

int CoordinatorLink::heartbeat_ms() const {
  absl::MutexLock lock(&mu_);
  return heartbeat_ms_;
}

bool CoordinatorLink::Register(bool first) {
  // Quick for a while, not for a number of tries: a call to an address that never
  // answers takes its whole deadline, and its failure must still be told soon.
  const auto quick_until = first ? Steady::now() + kQuickFor : Steady::now();
  for (int slow = 0; !stopping();) {
    v1::RegisterRequest req;
    req.set_name(options_.name);
    req.set_slots(options_.slots);
    req.set_version(std::string(kTrainingVersion));
    {
      absl::MutexLock lock(&mu_);
      if (worker_id_.empty() && spool_ != nullptr) {
        if (auto kept = spool_->Registration()) std::tie(worker_id_, secret_) = *kept;
      }
      req.set_resume_worker_id(worker_id_);
      req.set_resume_secret(secret_);
    }
    v1::RegisterReply reply;
    const grpc::Status st = stub_->Register(Context(5000).get(), req, &reply);
    if (st.ok()) {
      absl::MutexLock lock(&mu_);
      worker_id_ = reply.worker_id();
      secret_ = reply.worker_secret();
      heartbeat_ms_ = std::max(100, reply.heartbeat_ms());
      if (spool_ != nullptr) {
        if (auto kept = spool_->KeepRegistration(worker_id_, secret_); !kept.ok())
          Log(Cat("registration not kept for a restart: ", kept.message()));
      }
      Log(Cat(reply.resumed() ? "registered again as " : "registered as ", worker_id_, " with ",
              options_.coordinator, " (", options_.slots, " slots, heartbeat ", heartbeat_ms_, " ms, lease ",
              reply.lease_ms(), " ms)"));
      return true;
    }
    if (RefusedForGood(st.error_code())) {
      Log(Cat("coordinator refused registration: ", st.error_message()));
      return false;
    }
    if (Steady::now() < quick_until) {
      if (!Sleep(std::chrono::milliseconds(5))) return false;
      stub_ = NewStub();
      continue;
    }
    if (slow % 10 == 0) {
      const bool full = st.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED;
      Log(Cat("coordinator ", options_.coordinator,
              full ? " has no room for another worker (" : " unreachable (", st.error_message(),
              "); retrying"));
    }
    if (!Backoff(slow++)) return false;
  }
  return false;
}

void CoordinatorLink::Reregister() {
  absl::MutexLock lock(&register_mu_);
  Register();
}

void CoordinatorLink::Release(const v1::LeasedJob& job, const absl::Status& why, bool hand_back) {
  Log(Cat("job ", job.job_id(),
          hand_back ? " handed back" : " failed: ", hand_back ? "" : std::string(why.message())));
  for (int attempt = 0; attempt < 5; ++attempt) {
    v1::FailRequest req;
    Name(&req);
    req.set_job_id(job.job_id());
    req.set_lease_id(job.lease_id());
    req.set_error(std::string(why.message()));
    req.set_hand_back(hand_back);
    v1::FailReply reply;
    const grpc::Status st = stub_->Fail(Context(5000).get(), req, &reply);
    if (st.ok() || st.error_code() != grpc::StatusCode::UNAVAILABLE) return;
    // Not delivered: the lease expires and the job is requeued anyway.
    if (stopping() || !Backoff(attempt)) return;
  }
}

}  // namespace tells
