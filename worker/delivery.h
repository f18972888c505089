// Finished results on their way to the coordinator.
//
// A result waits in memory for up to 300 ms (kGather) for others to share its call, or
// until 32 are ready, or until the worker has nothing left running; then they go in one
// CompleteBatch call, which also tops the worker's queue up. Each result is settled by
// its outcome: recorded (or a duplicate) or refused for good, it is done with; not
// recorded for a passing reason (the coordinator away, or unable to write), it is kept
// in the spool and sent again from there, also after a restart. A coordinator that is
// there but keeps refusing to record is sent the spool again after 1, 2, 4, up to 16 s,
// not with every new result.
//
// Thread-safety: every method may be called from any thread; Run is the delivery
// thread's loop. Time comes from the Clock, so that the gathering and the pauses are
// tested without waiting (TakeDue and SpoolDue take the time).
#pragma once

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "tells/v1/tells.pb.h"
#include "worker/clock.h"
#include "worker/spool.h"

namespace tells {

// What the results are sent with: one CompleteBatch call.
class ResultSender {
 public:
  struct Reply {
    grpc::Status status;
    std::vector<v1::CompleteOutcome> outcomes;  // one per result when status is OK
  };
  virtual ~ResultSender() = default;
  // `lease`: the call may also lease jobs for the worker's queue.
  virtual Reply Send(google::protobuf::RepeatedPtrField<v1::CompletedJob>* results, bool lease) = 0;
};

inline constexpr size_t kBatch = 32;                    // results per call
inline constexpr size_t kBatchBytes = size_t{8} << 20;  // and bytes (the coordinator takes 16 MB)
inline constexpr std::chrono::milliseconds kGather{300};

// A result on its way.
struct Outgoing {
  v1::CompletedJob result;
  std::filesystem::path file;  // its spool file, once it has one
  SteadyTime finished;
};

class Delivery {
 public:
  // `idle` says whether the worker has nothing queued or running (no result follows soon).
  Delivery(ResultSender* sender, const Spool* spool, const Clock* clock, std::function<bool()> idle)
      : sender_(sender), spool_(spool), clock_(clock), idle_(std::move(idle)) {}

  void Post(v1::CompletedJob result);
  // Something `idle` depends on changed: look again now.
  void Wake();
  // The jobs whose results are on their way (posted, not settled), each once.
  std::vector<int64_t> Delivering() const;

  // The delivery thread: sends batches as they are due and passes over the spool when it
  // may hold results, until Stop; then returns (what is left stays for DeliverSpool).
  void Run();
  void Stop();
  // Sends everything in the spool (and anything that could not be written to it), a
  // batch at a time, until done or the coordinator is away.
  void DeliverSpool();

  // Run's parts. The batch due at `now`, taken out of the outbox (nothing while the
  // first result gathers company; everything when stopping).
  std::vector<Outgoing> TakeDue(SteadyTime now);
  // Sends a batch and settles each result. Returns false if the call did not reach the
  // coordinator.
  bool Send(std::vector<Outgoing>* batch, bool lease);
  // Whether a pass over the spool is due at `now`.
  bool SpoolDue(SteadyTime now) const;
  int64_t calls() const;  // CompleteBatch calls answered

 private:
  void Keep(Outgoing o);
  void Settle(const Outgoing& o);
  // Reads a spooled result into `o`; false when there is nothing to deliver (gone, or
  // unreadable and dropped: its job runs again).
  bool ReadSpooled(const std::filesystem::path& file, Outgoing* o);
  // One outcome of a batch: settled or kept; appends its log line.
  void Settle(Outgoing& o, const v1::CompleteOutcome& outcome, std::string* lines);

  ResultSender* const sender_;
  const Spool* const spool_;
  const Clock* const clock_;
  const std::function<bool()> idle_;
  mutable absl::Mutex mu_;
  std::deque<Outgoing> outbox_ ABSL_GUARDED_BY(mu_);     // finished, not yet sent
  std::vector<Outgoing> stranded_ ABSL_GUARDED_BY(mu_);  // not delivered and not spooled
  // (job, lease) of the results posted and not settled: a job run twice (its first lease
  // lost) has both results here until each is settled.
  std::set<std::pair<int64_t, int64_t>> delivering_ ABSL_GUARDED_BY(mu_);
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  bool wake_ ABSL_GUARDED_BY(mu_) = false;
  bool spool_dirty_ ABSL_GUARDED_BY(mu_) = true;   // the spool may hold results (at start: a previous run's)
  int64_t not_recorded_ ABSL_GUARDED_BY(mu_) = 0;  // results a reachable coordinator did not record
  SteadyTime next_spool_try_ ABSL_GUARDED_BY(mu_){};
  int spool_pause_ms_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t calls_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace tells
