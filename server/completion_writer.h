// Group commit of completions. A Complete or CompleteBatch handler checks its results on
// its own gRPC thread, then queues them here; one thread records everything queued with
// one transaction (Scheduler::CompleteGroup) and only then answers each call, so every
// acknowledged result is in the database. Under load a group holds whatever arrived
// during the previous write, so the cost of a commit is shared by many completions.
#pragma once

#include <grpcpp/grpcpp.h>

#include <functional>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "server/scheduler.h"
#include "tells/v1/tells.grpc.pb.h"

namespace tells {

// Results in one CompleteBatch call, at most.
inline constexpr int kMaxBatch = 256;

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
  // Writes each outcome into its call's reply (and the log); the call's own status.
  static grpc::Status Answer(const Item& item, const absl::StatusOr<bool>* outcomes);
  // The leases a CompleteBatch asked for, once its results are recorded.
  void LeaseWith(const Item& item);

  Scheduler* const scheduler_;
  const std::function<void()> on_written_;
  absl::Mutex mu_;
  std::vector<Item> queue_ ABSL_GUARDED_BY(mu_);
  size_t queued_ ABSL_GUARDED_BY(mu_) = 0;  // completions in queue_
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  std::thread thread_;
};

}  // namespace tells
