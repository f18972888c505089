// The worker's calls to its coordinator: one channel, a deadline and the token on every
// call, registration with quick first tries and then backoff, and the job hand-backs.
//
// Thread-safety: every method may be called from any thread.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <memory>
#include <random>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "tells/v1/tells.grpc.pb.h"
#include "worker/daemon.h"
#include "worker/spool.h"

namespace tells {

class CoordinatorLink {
 public:
  // `spool` keeps the registration for a restart; null: nothing is kept.
  CoordinatorLink(const DaemonOptions& options, const std::atomic<bool>* stop, const Spool* spool = nullptr);

  // Registers, retrying until it is refused for good (false) or the worker stops. With
  // `first` (nothing else uses the channel yet) the first tries come quickly, each on a
  // new channel, so that a worker started beside its coordinator registers as soon as
  // that listens.
  bool Register(bool first = false);
  // Registers anew (the coordinator forgot this worker); one at a time.
  void Reregister();
  std::string worker_id() const;
  int heartbeat_ms() const;
  // Names this worker in a request: its id and the secret that proves it.
  template <typename Request>
  void Name(Request* req) const {
    absl::MutexLock lock(&mu_);
    req->set_worker_id(worker_id_);
    req->set_worker_secret(secret_);
  }

  v1::Workers::Stub& stub() { return *stub_; }
  // A context with the token and a deadline `timeout_ms` from now.
  std::unique_ptr<grpc::ClientContext> Context(int timeout_ms) const;
  // Tells the coordinator a job is not coming: failed, or (hand_back) given back because
  // the worker stops. Retried while the coordinator is away, a few times.
  void Release(const v1::LeasedJob& job, const absl::Status& why, bool hand_back);

  // Sleeps for an exponential backoff with jitter; false if the worker stops meanwhile.
  bool Backoff(int attempt);
  bool stopping() const { return stop_->load(); }

 private:
  // A channel to the coordinator, with no history of failed connections.
  std::unique_ptr<v1::Workers::Stub> NewStub() const;
  bool Sleep(std::chrono::milliseconds d);

  const DaemonOptions options_;
  const std::atomic<bool>* const stop_;
  const Spool* const spool_;
  std::unique_ptr<v1::Workers::Stub>
      stub_;                 // replaced only by the first Register, before other threads start
  absl::Mutex register_mu_;  // one registration at a time
  mutable absl::Mutex mu_;
  std::string worker_id_ ABSL_GUARDED_BY(mu_);
  std::string secret_ ABSL_GUARDED_BY(mu_);
  int heartbeat_ms_ ABSL_GUARDED_BY(mu_) = 1000;
  std::mt19937 rng_ ABSL_GUARDED_BY(mu_);  // jitter only; never used for training
};

}  // namespace tells
