#include "server/scheduler.h"

#include <algorithm>
#include <chrono>

#include "common/base/secrets.h"
#include "common/base/status.h"
#include "common/base/strings.h"

namespace tells {
namespace {

int64_t SystemNowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace

absl::StatusOr<std::unique_ptr<Scheduler>> Scheduler::Create(Store* store, SchedulerOptions options) {
  if (!options.now_ms) options.now_ms = SystemNowMs;
  if (options.verify_seed.empty()) options.verify_seed = RandomHex(16);
  std::unique_ptr<Scheduler> s(new Scheduler(store, std::move(options)));
  if (auto st = s->Load(); !st.ok()) return st;
  return s;
}

absl::Status Scheduler::Load() {
  absl::MutexLock lock(&mu_);  // nobody else has the scheduler yet; the lock says the state is its
  auto snap = store_->Load();
  if (!snap.ok()) return snap.status();
  const int64_t now = Now();
  for (auto& r : snap->sweeps) {
    next_sweep_id_ = std::max(next_sweep_id_, r.id + 1);
    if (!r.request_id.empty()) by_request_[Cat(r.owner, "\n", r.request_id)].push_back(r.id);
    Sweep s;
    s.row = std::move(r);
    sweeps_.emplace(s.row.id, std::move(s));
  }
  for (auto& r : snap->jobs) {
    next_job_id_ = std::max(next_job_id_, r.id + 1);
    if (r.state == JobState::kLeased) {
      // Give the holder one lease period to heartbeat or complete before requeueing.
      r.lease_expiry_ms = now + options_.lease_ms;
    }
    Sweep& s = sweeps_.at(r.sweep_id);
    s.jobs.push_back(r.id);
    s.counts[r.state]++;
    if (r.reused) s.reused++;
    if (r.state == JobState::kPending) {
      s.pending.insert(r.id);
      with_pending_.insert(s.row.id);
    }
    if (r.state == JobState::kLeased) {
      s.leased++;
      leased_.insert(r.id);
    }
    if (r.alice_job != 0) bobs_of_[r.alice_job].push_back(r.id);
    const int64_t id = r.id;
    Job job;
    job.row = std::move(r);
    jobs_.emplace(id, std::move(job));
  }
  // Forgotten workers are not loaded; their numbers are still never given again.
  next_worker_ = std::max(next_worker_, snap->max_worker_number + 1);
  for (auto& r : snap->workers) workers_[r.id].row = std::move(r);
  for (auto& [id, job] : jobs_) {
    if (job.row.state == JobState::kLeased) {
      auto it = workers_.find(job.row.worker);
      if (it != workers_.end()) it->second.running.insert(id);
    }
  }
  // A crash between an Alice's completion and the unblocking of her Bobs leaves blocked
  // Bobs of a done Alice: resolve them now, as Complete would have.
  Batch unblock;
  for (auto& [id, job] : jobs_) {
    if (job.row.state != JobState::kBlocked || jobs_.at(job.row.alice_job).row.state != JobState::kDone)
      continue;
    auto r = ResolveBobLocked(job, now);
    if (!r.ok()) return r.status();
    unblock.jobs.push_back(*std::move(r));
  }
  if (auto st = ApplyLocked(unblock); !st.ok()) return st;
  for (const auto& r : unblock.jobs) SetJobLocked(jobs_.at(r.id), r);
  return absl::OkStatus();
}

void Scheduler::SetOnPending(std::function<void()> f) {
  absl::MutexLock lock(&mu_);
  on_pending_ = std::move(f);
}

void Scheduler::Notify() {
  std::function<void()> f;
  {
    absl::MutexLock lock(&mu_);
    f = on_pending_;
  }
  if (f) f();
}

absl::Status Scheduler::ApplyLocked(Batch& batch) {
  const size_t own = batch.jobs.size();
  for (int64_t id : dirty_) {
    bool present = false;
    for (size_t i = 0; i < own && !present; ++i) present = batch.jobs[i].id == id;
    if (!present) batch.jobs.push_back(jobs_.at(id).row);
  }
  if (auto st = store_->Apply(batch); !st.ok()) {
    batch.jobs.resize(own);
    if (st.code() != absl::StatusCode::kDataLoss) return st;
    // The file is damaged: nothing more is leased (a job run now could not be recorded),
    // and the callers keep what they sent (a worker spools its results) until it is restored.
    absl::Status damaged =
        absl::UnavailableError(Cat("the coordinator's database is damaged (", st.message(),
                                   "): it records and leases nothing until it is restored from a backup"));
    if (damaged_.ok()) {
      damaged_ = damaged;
      if (on_damaged_) on_damaged_(damaged_);
    }
    return damaged;
  }
  dirty_.clear();
  batch.jobs.resize(own);
  return absl::OkStatus();
}

void Scheduler::MarkDirtyLocked(int64_t job_id, int64_t now) {
  if (dirty_.empty()) dirty_since_ms_ = now;
  dirty_.insert(job_id);
}

void Scheduler::SetJobLocked(Job& job, JobRow row) {
  Sweep& s = sweeps_.at(row.sweep_id);
  const JobState old = job.row.state;
  if (old != row.state || job.row.id == 0) {
    if (job.row.id != 0) s.counts[old]--;
    s.counts[row.state]++;
  }
  if (old == JobState::kPending && s.pending.erase(row.id) == 1 && s.pending.empty())
    with_pending_.erase(row.sweep_id);
  if (row.state == JobState::kPending && s.pending.insert(row.id).second) with_pending_.insert(row.sweep_id);
  if (old == JobState::kLeased && job.row.id != 0) {
    s.leased--;
    leased_.erase(row.id);
    auto w = workers_.find(job.row.worker);
    if (w != workers_.end()) w->second.running.erase(row.id);
  }
  if (row.state == JobState::kLeased) {
    s.leased++;
    leased_.insert(row.id);
    workers_[row.worker].running.insert(row.id);
  }
  if (row.reused && !job.row.reused) s.reused++;
  if (row.state != JobState::kLeased) job.progress = IsTerminal(row.state) ? 1.0 : 0.0;
  job.row = std::move(row);
}

SweepInfo Scheduler::InfoLocked(const Sweep& s) const {
  SweepInfo info;
  info.row = s.row;
  info.counts = s.counts;
  info.total = static_cast<int64_t>(s.jobs.size());
  info.reused = s.reused;
  auto count = [&](JobState st) {
    auto it = s.counts.find(st);
    return it == s.counts.end() ? 0 : it->second;
  };
  const int64_t finished = count(JobState::kDone) + count(JobState::kFailed) + count(JobState::kCancelled);
  double progress = static_cast<double>(finished);
  for (int64_t id : leased_) {  // running jobs only: a watch asks often, and sweeps can be huge
    const Job& j = jobs_.at(id);
    if (j.row.sweep_id == s.row.id) progress += j.progress;
  }
  info.progress = info.total ? progress / static_cast<double>(info.total) : 1.0;
  if (s.row.cancelled) {
    info.state = finished == info.total ? SweepState::kCancelled : SweepState::kCancelling;
  } else if (finished == info.total) {
    info.state = count(JobState::kFailed) ? SweepState::kFailed : SweepState::kDone;
  } else {
    info.state = SweepState::kRunning;
  }
  const double elapsed = static_cast<double>(Now() - s.row.created_ms) / 1000.0;
  const double work_done = info.progress - static_cast<double>(s.reused) / std::max<int64_t>(info.total, 1);
  if (finished == info.total) {
    info.eta_seconds = 0.0;
  } else if (work_done > 0.01 && elapsed > 0.5) {
    info.eta_seconds = elapsed * (1.0 - info.progress) / work_done;
  }
  return info;
}

Scheduler::Sweep* Scheduler::FindSweepLocked(int64_t id, const std::string& name) {
  if (id != 0) {
    auto it = sweeps_.find(id);
    return it == sweeps_.end() ? nullptr : &it->second;
  }
  // The latest submission of that name. (clang-tidy 14 cannot parse std::views::reverse here.)
  for (auto it = sweeps_.rbegin(); it != sweeps_.rend(); ++it) {  // NOLINT(modernize-loop-convert)
    if (it->second.row.name == name) return &it->second;
  }
  return nullptr;
}

bool Scheduler::IsLeaseOf(const Job& job, int64_t lease_id, const std::string& worker_id) {
  if (worker_id.empty()) return false;
  if (job.row.lease_id == lease_id && job.row.worker == worker_id) return true;
  for (const auto& [id, w] : job.past_leases) {
    if (id == lease_id && w == worker_id) return true;
  }
  return false;
}

void Scheduler::RememberLease(Job& job) {
  if (job.row.lease_id == 0 || job.row.worker.empty()) return;
  if (job.past_leases.size() >= kPastLeases) job.past_leases.erase(job.past_leases.begin());
  job.past_leases.emplace_back(job.row.lease_id, job.row.worker);
}

void Scheduler::SetOnDamaged(std::function<void(const absl::Status&)> f) {
  absl::MutexLock lock(&mu_);
  on_damaged_ = std::move(f);
}

absl::Status Scheduler::Backup(const std::string& path) { return store_->Backup(path); }

size_t Scheduler::LeasedJobs() {
  absl::MutexLock lock(&mu_);
  return leased_.size();
}

absl::Status Scheduler::Tick(std::vector<ExpiredLease>* expired) {
  bool requeued = false;
  {
    absl::MutexLock lock(&mu_);
    const int64_t now = Now();
    Batch batch;
    for (int64_t id : leased_) {
      const Job& job = jobs_.at(id);
      if (job.row.lease_expiry_ms > now) continue;
      JobRow r = job.row;
      r.state = JobState::kPending;  // worker lost: not a failure; lease_id kept for re-attach
      r.updated_ms = now;
      batch.jobs.push_back(std::move(r));
    }
    const bool write_behind = !dirty_.empty() && now - dirty_since_ms_ >= kWriteBehindMs;
    if (batch.jobs.empty() && !write_behind) return absl::OkStatus();
    if (auto st = ApplyLocked(batch); !st.ok()) return st;
    for (const auto& r : batch.jobs) {
      if (expired != nullptr) expired->push_back(ExpiredLease{r.id, r.worker});
      SetJobLocked(jobs_.at(r.id), r);
    }
    requeued = !batch.jobs.empty();
  }
  if (requeued) Notify();
  return absl::OkStatus();
}

absl::Status Scheduler::Flush() {
  absl::MutexLock lock(&mu_);
  if (dirty_.empty()) return absl::OkStatus();
  Batch batch;  // ApplyLocked adds the unwritten leases
  return ApplyLocked(batch);
}

}  // namespace tells
