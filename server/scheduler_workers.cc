// Scheduler: workers, their registrations and heartbeats (scheduler.h).
#include "common/base/secrets.h"
#include "common/base/sha256.h"
#include "common/base/status.h"
#include "common/base/strings.h"
#include "server/scheduler.h"

namespace tells {

absl::StatusOr<std::vector<WorkerInfo>> Scheduler::Workers(bool all, size_t forgotten_limit,
                                                           int64_t* forgotten_left_out) {
  std::vector<WorkerInfo> out;
  // Every row, for `all`, read before the lock is taken, so that leases and results do not
  // wait on the store for a client's listing.
  WorkerRows rows;
  if (all) {
    auto read = store_->GetWorkers(forgotten_limit);
    if (!read.ok()) return read.status();
    rows = *std::move(read);
  }
  if (forgotten_left_out != nullptr) *forgotten_left_out = rows.forgotten_left_out;
  absl::MutexLock lock(&mu_);
  const int64_t now = Now();
  auto tracked = [&](const Worker& w) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    const WorkerState state = w.row.quarantined_ms != 0 ? WorkerState::kQuarantined
                              : w.leaving               ? WorkerState::kGone
                              : LostLocked(w, now)      ? WorkerState::kLost
                                                        : WorkerState::kAlive;
    return WorkerInfo{w.row, static_cast<int>(w.running.size()), state};
  };
  if (!all) {
    for (const auto& [id, w] : workers_) out.push_back(tracked(w));
    return out;
  }
  // Every row, in registration order; the tracked ones as the scheduler knows them now
  // (their rows in the store lag behind: last seen is written with other changes). One
  // registered since the rows were read is left out, as if listed a moment earlier.
  for (auto& r : rows.rows) {
    auto it = workers_.find(r.id);
    out.push_back(it != workers_.end() ? tracked(it->second)
                                       : WorkerInfo{std::move(r), 0, WorkerState::kForgotten});
  }
  return out;
}

absl::StatusOr<std::vector<WorkerRow>> Scheduler::ForgetWorkers() {
  if (options_.forget_workers_ms <= 0) return std::vector<WorkerRow>{};
  absl::MutexLock lock(&mu_);
  const int64_t now = Now();
  Batch batch;
  for (const auto& [id, w] : workers_) {
    // Never one that does not count as lost yet.
    if (!w.running.empty() || !LostLocked(w, now) || now - w.row.last_seen_ms < options_.forget_workers_ms)
      continue;
    batch.workers.push_back(w.row);
    batch.workers.back().forgotten_ms = now;
  }
  if (batch.workers.empty()) return batch.workers;
  if (auto st = ApplyLocked(batch); !st.ok()) return st;
  for (const auto& r : batch.workers) workers_.erase(r.id);
  return batch.workers;
}

absl::StatusOr<Registration> Scheduler::Register(const std::string& name, int32_t slots,
                                                 const std::string& resume_id,
                                                 const std::string& resume_secret) {
  absl::MutexLock lock(&mu_);
  const int64_t now = Now();
  const std::string secret = RandomHex(16);
  auto resumed = workers_.find(resume_id);
  if (!resume_id.empty() && resumed != workers_.end() &&
      EqualInConstantTime(Sha256Hex(resume_secret), resumed->second.row.secret_sha256)) {
    WorkerRow w = resumed->second.row;
    w.name = name;
    w.slots = slots;
    w.last_seen_ms = now;
    w.secret_sha256 = Sha256Hex(secret);  // the old secret is spent
    Batch batch;
    batch.workers.push_back(w);
    RETURN_IF_ERROR(ApplyLocked(batch));
    resumed->second.row = std::move(w);
    resumed->second.leaving = false;
    return Registration{resume_id, secret, true, options_.heartbeat_ms, options_.lease_ms, std::nullopt};
  }
  WorkerRow w;
  w.id = Cat(name.empty() ? "worker" : name, "-", next_worker_);
  w.name = name;
  w.slots = slots;
  w.registered_ms = now;
  w.last_seen_ms = now;
  w.secret_sha256 = Sha256Hex(secret);
  Batch batch;
  batch.workers.push_back(w);
  if (workers_.size() >= options_.max_workers) {
    // Room is made by forgetting, as ForgetWorkers would later, the longest silent worker
    // that no longer counts (stopped or lost) and holds nothing.
    const Worker* oldest = nullptr;
    for (const auto& [id, t] : workers_) {
      if (t.running.empty() && (t.leaving || LostLocked(t, now)) &&
          (oldest == nullptr || t.row.last_seen_ms < oldest->row.last_seen_ms))
        oldest = &t;
    }
    if (oldest == nullptr) {
      return absl::ResourceExhaustedError(Cat(workers_.size(),
                                              " workers are registered, each alive or holding a job; "
                                              "the coordinator's --max-workers is ",
                                              options_.max_workers));
    }
    batch.workers.push_back(oldest->row);
    batch.workers.back().forgotten_ms = now;
  }
  if (auto st = ApplyLocked(batch); !st.ok()) return st;
  ++next_worker_;
  Registration out{w.id, secret, false, options_.heartbeat_ms, options_.lease_ms, std::nullopt};
  if (batch.workers.size() > 1) {
    out.forgotten = batch.workers[1];
    workers_.erase(batch.workers[1].id);
  }
  workers_[w.id].row = w;
  return out;
}

absl::Status Scheduler::CheckWorker(const std::string& worker_id, const std::string& secret) {
  const std::string digest = Sha256Hex(secret);
  absl::MutexLock lock(&mu_);
  auto it = workers_.find(worker_id);
  if (it == workers_.end()) return absl::NotFoundError(Cat("unknown worker ", worker_id, ": register again"));
  if (!EqualInConstantTime(digest, it->second.row.secret_sha256)) {
    return absl::UnauthenticatedError(
        Cat("worker ", worker_id, ": the worker secret is not its registration's"));
  }
  return absl::OkStatus();
}

bool Scheduler::Leaving(const std::string& worker_id) {
  {
    absl::MutexLock lock(&mu_);
    auto it = workers_.find(worker_id);
    if (it == workers_.end() || it->second.leaving) return false;
    it->second.leaving = true;
  }
  Notify();  // parked lease calls try again, and this worker's end
  return true;
}

HeartbeatResult Scheduler::Heartbeat(const std::string& worker_id, const std::vector<RunningJob>& running,
                                     const std::vector<int64_t>* delivering) {
  HeartbeatResult out;
  {
    absl::MutexLock lock(&mu_);
    auto wit = workers_.find(worker_id);
    if (wit == workers_.end()) {
      out.reregister = true;
      for (const auto& r : running) out.cancel.push_back(r.job_id);
      return out;
    }
    const int64_t now = Now();
    wit->second.row.last_seen_ms = now;
    for (const auto& r : running) {
      auto it = jobs_.find(r.job_id);
      if (it == jobs_.end()) {
        out.cancel.push_back(r.job_id);
        continue;
      }
      Job& job = it->second;
      if (job.row.state == JobState::kLeased && job.row.lease_id == r.lease_id &&
          job.row.worker == worker_id) {
        job.row.lease_expiry_ms = now + options_.lease_ms;  // renewal lives in memory only
        job.progress = std::clamp(r.fraction, 0.0, 1.0);
      } else if (job.row.state == JobState::kPending && IsLeaseOf(job, r.lease_id, worker_id)) {
        // Its lease expired while the worker was unreachable; the worker is still running
        // it: re-attach. Only a lease this worker was given: one given back or failed (Fail
        // clears the worker) is not, nor one the worker names without having had it.
        if (job.row.lease_id != r.lease_id) RememberLease(job);
        JobRow row = job.row;
        row.state = JobState::kLeased;
        row.worker = worker_id;
        row.lease_id = r.lease_id;
        row.lease_expiry_ms = now + options_.lease_ms;
        SetJobLocked(job, row);
        job.progress = std::clamp(r.fraction, 0.0, 1.0);
        MarkDirtyLocked(r.job_id, now);
      } else if (job.row.state != JobState::kDone) {
        out.cancel.push_back(r.job_id);  // cancelled, failed, leased to someone else, or given back
      }
    }
    if (delivering != nullptr) RequeueUnheldLocked(wit->second, running, *delivering, now, &out);
  }
  if (!out.requeued.empty()) Notify();
  return out;
}

void Scheduler::RequeueUnheldLocked(Worker& worker, const std::vector<RunningJob>& running,
                                    const std::vector<int64_t>& delivering, int64_t now,
                                    HeartbeatResult* out) {
  std::set<int64_t> held(delivering.begin(), delivering.end());
  for (const auto& r : running) held.insert(r.job_id);
  std::vector<int64_t> lost;
  for (int64_t id : worker.running) {
    Job& job = jobs_.at(id);
    if (held.count(id) > 0) {
      job.unlisted = 0;
    } else if (now - job.row.updated_ms >= options_.heartbeat_ms && ++job.unlisted >= 2) {
      lost.push_back(id);  // a reply in flight is in the worker's next heartbeat at the latest
    }
  }
  for (int64_t id : lost) {
    Job& job = jobs_.at(id);
    JobRow row = job.row;
    row.state = JobState::kPending;  // not a failure; lease_id kept, should the worker re-attach
    row.updated_ms = now;
    SetJobLocked(job, row);
    job.unlisted = 0;
    MarkDirtyLocked(id, now);  // written behind: a crash meanwhile leaves it to lease expiry, as before
    out->requeued.push_back(id);
  }
}

}  // namespace tells
