// The gRPC layer: converts protos to domain types and calls the Scheduler (STYLE.md:
// the RPC class holds no scheduling logic). Callback API throughout; no handler blocks:
// long-polling leases and Watch streams are parked and served by one timer thread.
//
// Every call is authorised first (auth.h), then validated (ids, sizes, enum values);
// a bad request gets INVALID_ARGUMENT with a message naming the field.
#pragma once

#include <condition_variable>
#include <functional>
#include <list>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "server/auth.h"
#include "server/scheduler.h"
#include "tells/v1/tells.grpc.pb.h"

namespace tells {

class LeaseCall;
class WatchCall;

// Owns the parked calls (long-poll leases, Watch streams) and one thread that serves
// them when woken or when one is due, and ticks the scheduler (lease expiry) every 100 ms.
class ServiceHub {
 public:
  explicit ServiceHub(Scheduler* scheduler);
  ~ServiceHub();
  // Finishes every parked call and stops the thread. Idempotent.
  void Stop();
  // Jobs may be available: serve parked leases now.
  void Wake();
  // Sweeps may have changed, or a watch's client left: update Watch streams now (a
  // finished sweep's last update goes out at once instead of at the next interval).
  // Called after completions are recorded, a sweep is cancelled or a job fails.
  void WakeWatches();
  void Park(LeaseCall* call);
  void Add(WatchCall* call);
  void WatchWriteDone(WatchCall* call, bool ok);

 private:
  void Loop();
  Scheduler* scheduler_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::list<LeaseCall*> leases_;
  std::list<WatchCall*> watches_;
  bool stop_ = false;
  bool wake_ = false;
  bool wake_watches_ = false;
  std::thread thread_;
};

// Group commit of completions. A Complete or CompleteBatch handler reads and checks the
// result documents on its own gRPC thread, then queues them here; one thread records
// everything queued with one transaction (Scheduler::CompleteGroup) and only then
// answers each call, so every acknowledged result is in the database. Under load a group
// holds whatever arrived during the previous write, so the cost of a commit is shared by
// many completions.
class CompletionWriter {
 public:
  // `on_written` runs after each group is recorded and answered.
  CompletionWriter(Scheduler* scheduler, std::function<void()> on_written);
  ~CompletionWriter();
  // Answers what is queued, then stops the thread. Idempotent; Add after it answers at once.
  void Stop();
  // One Complete call: answered with the completion's status.
  void Add(grpc::ServerUnaryReactor* reactor, Completion completion, v1::CompleteReply* reply);
  // One CompleteBatch call: `completions[k]` answers `reply->outcomes(slots[k])`; the
  // call finishes OK once all of them are written (outcomes already set stay as they are).
  // With `lease_max_jobs` > 0 the call then leases up to that many jobs into the reply.
  void AddBatch(grpc::CallbackServerContext* ctx, grpc::ServerUnaryReactor* reactor,
                std::vector<Completion> completions, std::vector<int> slots, int lease_max_jobs,
                v1::CompleteBatchReply* reply);

 private:
  struct Item {
    grpc::ServerUnaryReactor* reactor;
    v1::CompleteReply* reply;             // a Complete call, or
    v1::CompleteBatchReply* batch;        // a CompleteBatch call
    std::vector<Completion> completions;  // moved into the group when written
    std::vector<int> slots;               // batch: the outcome of each completion
    std::vector<int64_t> job_ids;         // kept for the log
    std::string worker_id;
    grpc::CallbackServerContext* ctx = nullptr;  // batch: its call, and
    int lease_max_jobs = 0;                      // how many jobs to lease with it
  };
  void Enqueue(Item item);
  void Loop();
  void Write(std::vector<Item> items);
  Scheduler* scheduler_;
  std::function<void()> on_written_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<Item> queue_;
  size_t queued_ = 0;  // completions in queue_ (guarded by mu_)
  bool stop_ = false;
  std::thread thread_;
};

class TellsService final : public tells::v1::Tells::CallbackService {
 public:
  TellsService(Scheduler* scheduler, const Auth* auth, ServiceHub* hub)
      : scheduler_(scheduler), auth_(auth), hub_(hub) {}

  grpc::ServerUnaryReactor* Submit(grpc::CallbackServerContext* ctx, const v1::SubmitRequest* req,
                                   v1::SubmitReply* reply) override;
  grpc::ServerUnaryReactor* List(grpc::CallbackServerContext* ctx, const v1::ListRequest* req,
                                 v1::ListReply* reply) override;
  grpc::ServerUnaryReactor* Status(grpc::CallbackServerContext* ctx, const v1::SweepPage* req,
                                   v1::StatusReply* reply) override;
  grpc::ServerWriteReactor<v1::SweepSummary>* Watch(grpc::CallbackServerContext* ctx,
                                                    const v1::WatchRequest* req) override;
  grpc::ServerUnaryReactor* Cancel(grpc::CallbackServerContext* ctx, const v1::SweepRef* req,
                                   v1::CancelReply* reply) override;
  grpc::ServerUnaryReactor* Results(grpc::CallbackServerContext* ctx, const v1::SweepPage* req,
                                    v1::ResultsReply* reply) override;
  grpc::ServerUnaryReactor* Curves(grpc::CallbackServerContext* ctx, const v1::JobRef* req,
                                   v1::CurvesReply* reply) override;
  grpc::ServerUnaryReactor* Policy(grpc::CallbackServerContext* ctx, const v1::JobRef* req,
                                   v1::PolicyReply* reply) override;
  grpc::ServerUnaryReactor* Workers(grpc::CallbackServerContext* ctx, const v1::WorkersRequest* req,
                                    v1::WorkersReply* reply) override;
  grpc::ServerWriteReactor<v1::ExportChunk>* Export(grpc::CallbackServerContext* ctx,
                                                    const v1::ExportRequest* req) override;

 private:
  Scheduler* scheduler_;
  const Auth* auth_;
  ServiceHub* hub_;
};

class WorkerService final : public tells::v1::Workers::CallbackService {
 public:
  WorkerService(Scheduler* scheduler, const Auth* auth, ServiceHub* hub, CompletionWriter* writer)
      : scheduler_(scheduler), auth_(auth), hub_(hub), writer_(writer) {}

  grpc::ServerUnaryReactor* Register(grpc::CallbackServerContext* ctx, const v1::RegisterRequest* req,
                                     v1::RegisterReply* reply) override;
  grpc::ServerUnaryReactor* Lease(grpc::CallbackServerContext* ctx, const v1::LeaseRequest* req,
                                  v1::LeaseReply* reply) override;
  grpc::ServerUnaryReactor* Heartbeat(grpc::CallbackServerContext* ctx, const v1::HeartbeatRequest* req,
                                      v1::HeartbeatReply* reply) override;
  grpc::ServerUnaryReactor* Complete(grpc::CallbackServerContext* ctx, const v1::CompleteRequest* req,
                                     v1::CompleteReply* reply) override;
  grpc::ServerUnaryReactor* CompleteBatch(grpc::CallbackServerContext* ctx,
                                          const v1::CompleteBatchRequest* req,
                                          v1::CompleteBatchReply* reply) override;
  grpc::ServerUnaryReactor* Fail(grpc::CallbackServerContext* ctx, const v1::FailRequest* req,
                                 v1::FailReply* reply) override;

 private:
  Scheduler* scheduler_;
  const Auth* auth_;
  ServiceHub* hub_;
  CompletionWriter* writer_;
};

grpc::Status ToGrpc(const absl::Status& s);

}  // namespace tells
