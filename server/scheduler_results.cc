// Scheduler: completions and failures of leased jobs (scheduler.h).
#include "common/base/status.h"
#include "common/base/strings.h"
#include "server/scheduler.h"

namespace tells {

absl::StatusOr<bool> Scheduler::Complete(const std::string& worker_id, int64_t job_id, int64_t lease_id,
                                         const std::string& key, v1::Result result) {
  auto c = ReadCompletion(worker_id, job_id, lease_id, key, std::move(result));
  if (!c.ok()) return c.status();
  std::vector<Completion> group;
  group.push_back(*std::move(c));
  return CompleteGroup(std::move(group)).front();
}

absl::StatusOr<Completion> Scheduler::ReadCompletion(const std::string& worker_id, int64_t job_id,
                                                     int64_t lease_id, const std::string& key,
                                                     v1::Result result) {
  auto checked = CheckCompletedResult(std::move(result), key);
  if (!checked.ok()) {
    return absl::Status(checked.status().code(), Cat("job ", job_id, ": ", checked.status().message()));
  }
  return Completion{worker_id, job_id, lease_id, *std::move(checked)};
}

absl::StatusOr<Scheduler::Settled> Scheduler::AcceptLocked(Completion& c, int64_t now, Batch* batch) {
  const Job& job = jobs_.at(c.job_id);
  if (job.row.state == JobState::kBlocked) {
    return absl::FailedPreconditionError(Cat("job ", c.job_id, " was never leased"));
  }
  // Only from the lease it answers, or an earlier lease of the job, and the worker that
  // held it: a result made up by hand names no such lease.
  if (!IsLeaseOf(job, c.lease_id, c.worker_id)) {
    return absl::FailedPreconditionError(
        Cat("job ", c.job_id, ": lease ", c.lease_id, " is not one it was given to ", c.worker_id));
  }
  if (c.result.key != job.row.key) {
    return absl::InvalidArgumentError(
        Cat("job ", c.job_id, ": result key ", c.result.key, " is not the job's key ", job.row.key));
  }
  if (c.result.policy.empty() != (job.row.role != Role::kAlice)) {
    return absl::InvalidArgumentError(
        Cat("job ", c.job_id, ": ",
            job.row.role != Role::kAlice ? Cat("a ", RoleName(job.row.role), "'s result carries no policy")
                                         : "an Alice's result carries her policy"));
  }
  auto wit = workers_.find(c.worker_id);
  if (wit != workers_.end() && wit->second.row.quarantined_ms != 0) {
    return absl::FailedPreconditionError(Cat(
        "worker ", c.worker_id, " is quarantined: its results are not recorded until an admin clears it"));
  }
  if (ChosenForVerifying(job.row)) return VerifyIntoBatchLocked(job, c, now, batch);
  RecordLocked(job, c, false, now, batch);
  return Settled::kRecorded;
}

void Scheduler::RecordLocked(const Job& job, Completion& c, bool verified, int64_t now, Batch* batch) {
  ResultRow result{c.result.key, c.result.digest, std::move(c.result.metrics), std::move(c.result.curves), {},
                   now};
  if (!c.result.policy.empty()) {
    result.policy_digest = c.result.policy_digest;
    batch->policies.emplace_back(result.policy_digest, std::move(c.result.policy));
  }
  batch->results.push_back(std::move(result));
  JobRow done = job.row;
  done.state = JobState::kDone;
  done.error.clear();
  done.updated_ms = now;
  done.verified = verified;
  if (done.lease_id != c.lease_id) done.worker = c.worker_id;  // a late but valid result
  batch->jobs.push_back(std::move(done));
}

std::vector<absl::StatusOr<bool>> Scheduler::CompleteGroup(std::vector<Completion> group) {
  std::vector<absl::StatusOr<bool>> out(group.size(), false);
  bool changed = false;
  {
    absl::MutexLock lock(&mu_);
    const int64_t now = Now();
    Batch batch;
    std::vector<size_t> accepted;                 // indexes into group; batch.jobs[k] is accepted[k]'s row
    std::vector<size_t> recorded;                 // those whose results are recorded
    std::map<std::string, int64_t> completed_by;  // worker id -> completions in this group
    std::set<int64_t> in_group;
    staged_runs_.clear();
    staged_quarantine_.clear();
    for (size_t i = 0; i < group.size(); ++i) {
      Completion& c = group[i];
      auto it = jobs_.find(c.job_id);
      if (it == jobs_.end()) {
        out[i] = absl::NotFoundError(Cat("no job ", c.job_id));
        continue;
      }
      auto wit = workers_.find(c.worker_id);
      if (wit != workers_.end()) wit->second.row.last_seen_ms = now;
      // First valid completion wins: a job already finished (or cancelled) drops it.
      if (IsTerminal(it->second.row.state) || in_group.contains(c.job_id)) continue;
      auto settled = AcceptLocked(c, now, &batch);
      if (!settled.ok()) {
        out[i] = settled.status();
        continue;
      }
      if (*settled == Settled::kDropped) continue;
      if (wit != workers_.end()) completed_by[c.worker_id]++;
      in_group.insert(c.job_id);
      accepted.push_back(i);
      if (*settled == Settled::kRecorded) recorded.push_back(i);
    }
    if (accepted.empty()) return out;
    for (const auto& [id, n] : completed_by) staged_quarantine_.try_emplace(id);  // every worker row once
    for (const auto& [id, why] : staged_quarantine_) {
      auto wit = workers_.find(id);
      if (wit == workers_.end()) continue;
      batch.workers.push_back(wit->second.row);
      batch.workers.back().completed += completed_by.count(id) ? completed_by[id] : 0;
      if (!why.empty()) {
        batch.workers.back().quarantined_ms = now;
        batch.workers.back().quarantine_reason = why;
      }
    }
    if (auto st = ApplyLocked(batch); !st.ok()) {
      for (size_t i : accepted) out[i] = st;
      return out;
    }
    for (const WorkerRow& w : batch.workers) workers_.at(w.id).row = w;
    for (auto& [job, run] : staged_runs_) runs_[job].push_back(std::move(run));
    for (size_t k = 0; k < accepted.size(); ++k) {  // ApplyLocked leaves the batch's own rows as they were
      SetJobLocked(jobs_.at(batch.jobs[k].id), std::move(batch.jobs[k]));
      out[accepted[k]] = true;
    }
    for (size_t i : recorded) runs_.erase(group[i].job_id);
    Batch failed_bobs;  // of Alices that failed verification; on a restart they are failed again
    for (size_t i : accepted) {
      if (jobs_.at(group[i].job_id).row.state == JobState::kFailed)
        AddFailedBobsLocked(group[i].job_id, now, &failed_bobs);
    }
    if (!failed_bobs.jobs.empty() && ApplyLocked(failed_bobs).ok()) {
      for (const auto& r : failed_bobs.jobs) SetJobLocked(jobs_.at(r.id), r);
    }
    changed = UnblockBobsLocked(group, recorded, now, &out) || recorded.size() < accepted.size();
    // Nothing left to run: the database may as well be made whole now, while clients read
    // their results, rather than when the coordinator closes it.
    if (leased_.empty() && with_pending_.empty()) store_->CheckpointSoon(true);
  }
  if (changed) Notify();
  return out;
}

bool Scheduler::UnblockBobsLocked(const std::vector<Completion>& group, const std::vector<size_t>& accepted,
                                  int64_t now, std::vector<absl::StatusOr<bool>>* out) {
  // A second, separate batch: the results are safe already, and on a restart blocked Bobs
  // of done Alices are resolved again by the same code. A Bob that cannot be resolved
  // fails his Alice's call, which the worker retries.
  Batch unblock;
  std::vector<size_t> unblocking;  // indexes into group whose Alice has Bobs in `unblock`
  for (size_t i : accepted) {
    auto bobs = bobs_of_.find(group[i].job_id);
    if (bobs == bobs_of_.end()) continue;
    std::vector<JobRow> rows;
    absl::Status st;
    for (int64_t b : bobs->second) {
      const Job& bob = jobs_.at(b);
      if (bob.row.state != JobState::kBlocked) continue;
      auto r = ResolveBobLocked(bob, now);
      if (!r.ok()) {
        st = r.status();
        break;
      }
      rows.push_back(*std::move(r));
    }
    if (!st.ok()) {
      (*out)[i] = st;
      continue;
    }
    if (rows.empty()) continue;
    for (auto& r : rows) unblock.jobs.push_back(std::move(r));
    unblocking.push_back(i);
  }
  if (auto st = ApplyLocked(unblock); !st.ok()) {
    for (size_t i : unblocking) (*out)[i] = st;
    return false;
  }
  for (const auto& r : unblock.jobs) SetJobLocked(jobs_.at(r.id), r);
  return !unblock.jobs.empty();
}

void Scheduler::AddFailedBobsLocked(int64_t alice_job, int64_t now, Batch* batch) {
  auto bobs = bobs_of_.find(alice_job);
  if (bobs == bobs_of_.end()) return;
  for (int64_t b : bobs->second) {
    JobRow br = jobs_.at(b).row;
    if (IsTerminal(br.state)) continue;
    br.state = JobState::kFailed;
    br.error = Cat("alice job ", alice_job, " failed");
    br.updated_ms = now;
    batch->jobs.push_back(std::move(br));
  }
}

absl::StatusOr<bool> Scheduler::Fail(const std::string& worker_id, int64_t job_id, int64_t lease_id,
                                     const std::string& error, bool hand_back) {
  bool requeued = false;
  {
    absl::MutexLock lock(&mu_);
    auto it = jobs_.find(job_id);
    if (it == jobs_.end()) return absl::NotFoundError(Cat("no job ", job_id));
    Job& job = it->second;
    if (job.row.state != JobState::kLeased || job.row.lease_id != lease_id || job.row.worker != worker_id) {
      return false;  // stale: the job moved on without this lease
    }
    const int64_t now = Now();
    Batch batch;
    JobRow r = job.row;
    r.updated_ms = now;
    r.worker.clear();
    r.error = error.substr(0, 2000);
    if (hand_back) {
      r.state = JobState::kPending;
    } else {
      r.attempts++;
      r.state = r.attempts >= options_.max_attempts ? JobState::kFailed : JobState::kPending;
    }
    batch.jobs.push_back(r);
    if (r.state == JobState::kFailed) AddFailedBobsLocked(job_id, now, &batch);
    if (auto st = ApplyLocked(batch); !st.ok()) return st;
    for (const auto& row : batch.jobs) SetJobLocked(jobs_.at(row.id), row);
    requeued = r.state == JobState::kPending;
  }
  if (requeued) Notify();
  return true;
}

}  // namespace tells
