// The scheduler: sweeps, the job DAG (Bobs wait for their Alice), leases, retries,
// cancellation, fair share and result reuse. A plain C++ class with no networking, so it
// is tested directly (tests/unit/scheduler_test.cc); rpc.cc only converts protos.
//
// State lives in memory and is written through to the Store before any change is
// acknowledged: every method that changes something builds one Batch, applies it, and
// only then updates memory. A failed write (a full disk) changes nothing and returns the
// error, so the caller (a worker) retries later and nothing is lost or recorded twice.
// On construction the state is reloaded from the store; leased jobs get one lease
// period to be heartbeated or completed by the worker that holds them. The exception
// to write-through is a new lease (see dirty_), which is written with the next batch.
// Job documents stay in the store; memory holds only what scheduling needs.
//
// Thread-safety: all public methods are safe to call concurrently (one mutex, mu_; the
// methods named ...Locked require it). The methods are split by what they are about:
// scheduler.cc (loading, bookkeeping, ticks), scheduler_sweeps.cc, scheduler_leases.cc,
// scheduler_results.cc and scheduler_workers.cc.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <unordered_map>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "server/checked_result.h"
#include "server/lease_policy.h"
#include "server/store.h"
#include "server/sweep.h"

namespace tells {

struct SchedulerOptions {
  int64_t lease_ms = 30000;
  int64_t heartbeat_ms = 5000;
  int max_attempts = 3;  // runs of a job that may fail before it is failed for good
  // A worker that has not been heard from for this long (stopped, or lost) and holds no
  // job is forgotten: no longer listed, walked or loaded (its row stays, marked). 0: never.
  int64_t forget_workers_ms = 3600 * 1000;
  // Workers tracked at once. A registration beyond it forgets the longest silent one that
  // is lost or gone and holds no job; with none such, it is refused (RESOURCE_EXHAUSTED).
  size_t max_workers = 10000;
  SweepLimits limits;
  // The share of jobs whose results are verified by replication: run again on another
  // worker and recorded only when two runs agree (scheduler_verify.cc). Which jobs, is
  // drawn from each job's key and this seed, which workers do not know (so a liar cannot
  // tell which of its jobs are checked); empty: a random one at every start.
  double verify_fraction = 0.0;
  std::string verify_seed;
  std::function<int64_t()> now_ms;  // injectable clock; default: the system clock
};

enum class SweepState { kRunning, kCancelling, kDone, kFailed, kCancelled };
inline bool IsOver(SweepState s) {
  return s == SweepState::kDone || s == SweepState::kFailed || s == SweepState::kCancelled;
}
enum class WorkerState {
  kAlive,
  kLost,         // no heartbeat or call for three heartbeat intervals
  kGone,         // said it is stopping
  kForgotten,    // no longer tracked (SchedulerOptions::forget_workers_ms)
  kQuarantined,  // its result was outvoted by two others: leased nothing until an admin clears it
};

struct SweepInfo {
  SweepRow row;
  std::map<JobState, int64_t> counts;
  int64_t total = 0;
  int64_t reused = 0;
  SweepState state = SweepState::kRunning;
  double progress = 0.0;
  double eta_seconds = -1.0;
};

struct JobInfo {
  JobRow row;
  double progress = 0.0;
  std::map<std::string, double> metrics;  // finished jobs, when asked for
};

struct WorkerInfo {
  WorkerRow row;
  int running = 0;
  WorkerState state = WorkerState::kAlive;
};

struct Lease {
  int64_t job_id = 0;
  int64_t lease_id = 0;
  std::string job_json;
  std::string key;
  std::string alice_policy;  // a Bob's: his Alice's, a serialized tells.v1.Policy
};

struct Registration {
  std::string worker_id;
  std::string secret;    // what the worker's every later call proves its identity with
  bool resumed = false;  // the worker's previous registration, taken up again
  int64_t heartbeat_ms = 0;
  int64_t lease_ms = 0;
  std::optional<WorkerRow> forgotten;  // the worker forgotten to make room (max_workers)
};

struct RunningJob {
  int64_t job_id = 0;
  int64_t lease_id = 0;
  double fraction = 0.0;
};

// A completion whose result has been checked (outside the lock).
struct Completion {
  std::string worker_id;
  int64_t job_id = 0;
  int64_t lease_id = 0;
  CheckedResult result;  // result.key is the key the worker claims (checked against the job's)
};

// A sweep file to submit: one sweep, or several as YAML documents, stored all or none.
struct Submission {
  std::string yaml;
  std::string source;                        // the file's name, for error messages
  int32_t priority = 0;                      // overrides the file's `priority:` when non-zero
  std::map<std::string, std::string> files;  // map files, path as written -> text
  std::string owner;                         // who submits it: the NAME of the caller's token
  std::string request_id;  // the client's: a submit again with the same owner and id is a retry
  absl::Time deadline = absl::InfiniteFuture();  // the call's: past it, nothing is stored
};
struct Submitted {
  std::vector<SweepInfo> sweeps;  // in the file's order
  bool retry = false;             // the request id's first submit made them
};

struct ExpiredLease {
  int64_t job_id = 0;
  std::string worker_id;  // who held it
};

struct HeartbeatResult {
  std::vector<int64_t> cancel;
  std::vector<int64_t> requeued;  // leased to the worker, not held by it: the lease reply was lost
  bool reregister = false;
};

class Scheduler {
 public:
  static absl::StatusOr<std::unique_ptr<Scheduler>> Create(Store* store, SchedulerOptions options);

  // Client side. A sweep is named by id, or by name (its latest submission) when id is 0.
  absl::StatusOr<Submitted> Submit(const Submission& submission);
  // One sweep, as a file of one document is submitted.
  absl::StatusOr<SweepInfo> Submit(const std::string& yaml, const std::string& source, int32_t priority,
                                   const std::map<std::string, std::string>& files);
  std::vector<SweepInfo> List();
  absl::StatusOr<SweepInfo> GetSweep(int64_t id, const std::string& name);
  // A page of a sweep's jobs in id order: those after `after_job`, at most `max_jobs`;
  // `*more` (if given) says whether others follow.
  absl::StatusOr<std::vector<JobInfo>> Jobs(int64_t sweep_id, bool with_metrics, int64_t after_job = 0,
                                            size_t max_jobs = SIZE_MAX, bool* more = nullptr);
  absl::StatusOr<int64_t> Cancel(int64_t sweep_id);
  // A done job's curves, a serialized tells.v1.Curves; an Alice's policy, a serialized
  // tells.v1.Policy.
  absl::StatusOr<std::string> Curves(int64_t job_id);
  absl::StatusOr<std::string> Policy(int64_t job_id);
  // Lets a quarantined worker be leased jobs again (an admin's call).
  absl::StatusOr<WorkerInfo> ClearQuarantine(const std::string& worker_id);
  // What verification by replication found since the last call, as log lines.
  std::vector<std::string> TakeVerifyEvents();
  // The workers tracked; with `all`, the `forgotten_limit` most recently registered
  // forgotten ones too (read from the store), and `*forgotten_left_out` (if given) how
  // many older forgotten ones are not listed.
  absl::StatusOr<std::vector<WorkerInfo>> Workers(bool all = false, size_t forgotten_limit = SIZE_MAX,
                                                  int64_t* forgotten_left_out = nullptr);
  // How many jobs are leased (running, or finished with their results on the way).
  size_t LeasedJobs();
  absl::Status Backup(const std::string& path);

  // Worker side. A worker that restarts may take up its previous registration (its id and
  // secret, kept in its spool) while the coordinator still tracks it: its spooled results
  // answer leases given to that id. Otherwise it is registered anew.
  absl::StatusOr<Registration> Register(const std::string& name, int32_t slots,
                                        const std::string& resume_id = "",
                                        const std::string& resume_secret = "");
  // Whether `secret` is the one `worker_id`'s registration was given: Unauthenticated if
  // not, NotFound if the worker is not tracked (it should register again).
  absl::Status CheckWorker(const std::string& worker_id, const std::string& secret);
  // Non-blocking: the jobs available now, at most max_jobs.
  absl::StatusOr<std::vector<Lease>> TryLease(const std::string& worker_id, int max_jobs);
  // With `delivering` (the jobs whose results are on their way), `running` and it list
  // every job the worker holds: a job leased to it that two such heartbeats in a row leave
  // out, leased at least a heartbeat interval before, never reached it and is requeued.
  HeartbeatResult Heartbeat(const std::string& worker_id, const std::vector<RunningJob>& running,
                            const std::vector<int64_t>* delivering = nullptr);
  // The worker is stopping (it said so, or handed a job back): from now on TryLease gives
  // it nothing, with FAILED_PRECONDITION, and its parked lease calls end.
  // Returns true if this call is what marked it (false: unknown, or marked already).
  bool Leaving(const std::string& worker_id);
  // Returns true if this completion was recorded, false for a duplicate or late one.
  absl::StatusOr<bool> Complete(const std::string& worker_id, int64_t job_id, int64_t lease_id,
                                const std::string& key, v1::Result result);
  // Complete in two steps, for group commit: checking the result needs no lock, and a
  // group of completions is recorded with one write. One outcome per completion, in order;
  // a failed write fails every completion of the group and changes nothing.
  static absl::StatusOr<Completion> ReadCompletion(const std::string& worker_id, int64_t job_id,
                                                   int64_t lease_id, const std::string& key,
                                                   v1::Result result);
  std::vector<absl::StatusOr<bool>> CompleteGroup(std::vector<Completion> group);
  // A failed (or, with hand_back, returned) lease: true if the job was changed, false
  // for a stale one (the job moved on without this lease), which is ignored.
  absl::StatusOr<bool> Fail(const std::string& worker_id, int64_t job_id, int64_t lease_id,
                            const std::string& error, bool hand_back);

  // Requeues expired leases, and says which (if `expired` is given). Call periodically.
  absl::Status Tick(std::vector<ExpiredLease>* expired = nullptr);
  // Writes the leases held only in memory (see dirty_): a coordinator that stops calls it
  // once no more results can arrive, so that its database shows every job it had leased.
  absl::Status Flush();
  // Forgets the workers SchedulerOptions::forget_workers_ms says to; returns them.
  absl::StatusOr<std::vector<WorkerRow>> ForgetWorkers();
  // Called (outside the lock) whenever jobs may have become available to lease.
  void SetOnPending(std::function<void()> f);
  // Called once, under the lock (it must not call the scheduler), when a write finds the
  // database damaged: from then on nothing is leased, and writes fail with UNAVAILABLE.
  void SetOnDamaged(std::function<void(const absl::Status&)> f);

  const SchedulerOptions& options() const { return options_; }

 private:
  struct Job {
    JobRow row;
    double progress = 0.0;
    int unlisted = 0;  // heartbeats in a row of its lease holder that left it out
    // The job's earlier leases (id, worker), newest last, at most kPastLeases: a late
    // result of one of them is still accepted. In memory only: after a restart, only the
    // lease in the row is.
    std::vector<std::pair<int64_t, std::string>> past_leases;
  };
  static constexpr size_t kPastLeases = 8;
  // Whether (lease_id, worker_id) is the job's lease now or one of its past ones.
  static bool IsLeaseOf(const Job& job, int64_t lease_id, const std::string& worker_id);
  // The job's row takes a new lease: the one it had (if any) goes to its past leases.
  static void RememberLease(Job& job);
  struct Sweep {
    SweepRow row;
    std::vector<int64_t> jobs;  // in id order: created so, and loaded so
    std::set<int64_t> pending;  // ordered by id: Alices before their Bobs
    int64_t leased = 0;
    std::map<JobState, int64_t> counts;
    int64_t reused = 0;
  };
  struct Worker {
    WorkerRow row;
    std::set<int64_t> running;
    bool leaving = false;  // in memory only: a restarted worker registers anew
  };

  Scheduler(Store* store, SchedulerOptions options) : store_(store), options_(std::move(options)) {}
  absl::Status Load();
  int64_t Now() const { return options_.now_ms(); }
  void Notify() ABSL_LOCKS_EXCLUDED(mu_);
  SweepInfo InfoLocked(const Sweep& s) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  Sweep* FindSweepLocked(int64_t id, const std::string& name) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Moves a job (in memory) to a new row, keeping the sweep's indexes in step.
  void SetJobLocked(Job& job, JobRow row) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Applies a batch together with the lease changes not yet written (write-behind), then
  // marks them clean. Every write goes through here.
  absl::Status ApplyLocked(Batch& batch) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void MarkDirtyLocked(int64_t job_id, int64_t now) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  // Submit's parts: a sweep's rows, with the ids given (Alices done where their results
  // are stored, Bobs blocked), added to `batch`; then, once they are in, the Bobs of
  // Alices that were done already. A retry's sweeps, if `in` is one.
  absl::Status SweepBatchLocked(SweepPlan& plan, const std::string& yaml, const Submission& in,
                                int64_t sweep_id, int64_t first_job, int64_t now, Batch* batch)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void AddJobsLocked(std::vector<JobRow>& rows) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  std::optional<Submitted> RetriedLocked(const Submission& in) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status ResolveReadyBobsLocked(const std::vector<int64_t>& bobs, int64_t now)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // A Bob's Alice's policy (a serialized tells.v1.Policy) and digest.
  absl::StatusOr<std::string> AlicePolicyOfLocked(const Job& bob) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::StatusOr<std::string> AlicePolicyDigestLocked(const Job& alice) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // A blocked Bob of a done Alice, keyed, and done if its result is already stored.
  absl::StatusOr<JobRow> ResolveBobLocked(const Job& bob, int64_t now) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  // TryLease's parts (lease_policy.h): the asking worker's share, and the jobs it gets.
  ShareInputs ShareInputsLocked(const Worker& asking, int64_t now) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  std::vector<int64_t> PickJobsLocked(int n, const std::string& worker) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  // CompleteGroup's parts: a completion's rows added to the batch (or why not), and the
  // Bobs of the group's Alices unblocked; true if any was.
  enum class Settled {
    kRecorded,     // its result and the job's done row are in the batch
    kNotRecorded,  // the job's row only: it runs again to verify the result, or failed to
    kDropped,      // nothing: the worker ran this job for verification already
  };
  absl::StatusOr<Settled> AcceptLocked(Completion& c, int64_t now, Batch* batch)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The rows of an Alice's Bobs that have not finished, failed with her, added to the batch.
  void AddFailedBobsLocked(int64_t alice_job, int64_t now, Batch* batch) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The result's row, and the job's done row, added to the batch.
  void RecordLocked(const Job& job, Completion& c, bool verified, int64_t now, Batch* batch)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  // Verification by replication (scheduler_verify.cc). A run of a job chosen for it.
  struct Run {
    std::string worker;
    CheckedResult result;
  };
  enum class Verdict { kRecord, kRunAgain, kNoAgreement, kDuplicate };
  bool ChosenForVerifying(const JobRow& row) const;
  // What a checked completion of a chosen job does: `*winner` is the run to record (for
  // kRecord), `*outvoted` the workers whose runs disagreed with the majority.
  Verdict VerifyLocked(const Job& job, const Completion& c, size_t* winner,
                       std::vector<std::string>* outvoted) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Adds the rows a chosen job's completion changes; the outvoted workers go to
  // staged_quarantine_.
  Settled VerifyIntoBatchLocked(const Job& job, Completion& c, int64_t now, Batch* batch)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Whether `worker` ran `job` already (for verification): it is not leased it again.
  bool RanLocked(int64_t job, const std::string& worker) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  bool UnblockBobsLocked(const std::vector<Completion>& group, const std::vector<size_t>& accepted,
                         int64_t now, std::vector<absl::StatusOr<bool>>* out)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  // No heartbeat or call from the worker for three heartbeat intervals.
  bool LostLocked(const Worker& w, int64_t now) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    return now - w.row.last_seen_ms > 3 * options_.heartbeat_ms;
  }
  // Heartbeat's requeue of jobs leased to `worker` that it does not hold (see Heartbeat).
  void RequeueUnheldLocked(Worker& worker, const std::vector<RunningJob>& running,
                           const std::vector<int64_t>& delivering, int64_t now, HeartbeatResult* out)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  Store* const store_;
  const SchedulerOptions options_;
  absl::Mutex mu_;
  std::map<int64_t, Sweep> sweeps_ ABSL_GUARDED_BY(mu_);
  std::unordered_map<int64_t, Job> jobs_ ABSL_GUARDED_BY(mu_);
  std::unordered_map<int64_t, std::vector<int64_t>> bobs_of_ ABSL_GUARDED_BY(mu_);
  // The sweeps each (owner, request id) made: "owner\nid" -> sweep ids.
  std::map<std::string, std::vector<int64_t>> by_request_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, Worker> workers_ ABSL_GUARDED_BY(mu_);
  int64_t next_sweep_id_ ABSL_GUARDED_BY(mu_) = 1;
  int64_t next_job_id_ ABSL_GUARDED_BY(mu_) = 1;
  int64_t next_worker_ ABSL_GUARDED_BY(mu_) = 1;
  int64_t drained_checkpoint_ms_ ABSL_GUARDED_BY(mu_) = 0;  // when TryLease last asked for a checkpoint
  std::function<void()> on_pending_ ABSL_GUARDED_BY(mu_);
  absl::Status damaged_ ABSL_GUARDED_BY(mu_);
  // Runs of jobs chosen for verification that are not recorded yet, by job id; staged
  // ones join once their batch is written. In memory only: after a restart a job starts
  // its runs again.
  std::unordered_map<int64_t, std::vector<Run>> runs_ ABSL_GUARDED_BY(mu_);
  std::vector<std::pair<int64_t, Run>> staged_runs_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, std::string> staged_quarantine_ ABSL_GUARDED_BY(mu_);  // worker -> why
  std::vector<std::string> verify_events_
      ABSL_GUARDED_BY(mu_);  // not OK once a write found the database damaged
  std::function<void(const absl::Status&)> on_damaged_ ABSL_GUARDED_BY(mu_);
  // Jobs whose lease changed in memory but not yet in the store. Leases are written
  // behind, with the next batch, or by Tick once the oldest has waited kWriteBehindMs:
  // losing one in a crash only makes the job pending again, and its worker re-attaches
  // by heartbeat or completes it anyway. While results come in, their batches carry the
  // leases and Tick writes nothing.
  static constexpr int64_t kWriteBehindMs = 1000;
  std::set<int64_t> dirty_ ABSL_GUARDED_BY(mu_);
  int64_t dirty_since_ms_ ABSL_GUARDED_BY(mu_) = 0;  // when dirty_ last became non-empty
  std::set<int64_t> leased_
      ABSL_GUARDED_BY(mu_);  // every job in state leased, so that Tick need not scan them all
  // The sweeps with a pending job, in id order, so that a lease need not walk every sweep
  // ever submitted.
  std::set<int64_t> with_pending_ ABSL_GUARDED_BY(mu_);
};

}  // namespace tells
