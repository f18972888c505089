// Scheduler: leasing jobs to workers (scheduler.h), by the policy of lease_policy.h.
#include "common/base/secrets.h"
#include "common/base/status.h"
#include "common/base/strings.h"
#include "server/lease_policy.h"
#include "server/scheduler.h"

namespace tells {

ShareInputs Scheduler::ShareInputsLocked(const Worker& asking, int64_t now) const {
  ShareInputs in;
  for (int64_t id : with_pending_) {
    const Sweep& s = sweeps_.at(id);
    if (!s.row.cancelled) in.left += static_cast<int64_t>(s.pending.size());
  }
  auto live = [&](const Worker& w) { return !w.leaving && now - w.row.last_seen_ms <= options_.lease_ms; };
  for (const auto& [id, w] : workers_) {
    if (live(w)) in.live_slots += w.row.slots;
  }
  for (int64_t id : leased_) {
    const std::string& holder = jobs_.at(id).row.worker;
    if (holder == asking.row.id) ++in.mine;
    auto h = workers_.find(holder);
    if (h != workers_.end() && live(h->second)) ++in.left;
  }
  in.slots = asking.row.slots;
  return in;
}

std::vector<int64_t> Scheduler::PickJobsLocked(int n, const std::string& worker) const {
  std::vector<SweepLoad> loads;
  std::vector<std::set<int64_t>::const_iterator> next;  // each sweep's next pending job
  for (int64_t id : with_pending_) {
    const Sweep& s = sweeps_.at(id);
    if (s.row.cancelled) continue;
    loads.push_back({s.row.priority, s.leased, static_cast<int64_t>(s.pending.size())});
    next.push_back(s.pending.begin());
  }
  std::vector<int64_t> picked;
  while (static_cast<int>(picked.size()) < n) {
    const size_t k = PickSweep(loads);
    if (k == kNoSweep) break;
    // A job being verified goes to a worker that has not run it yet.
    const int64_t job = *next[k]++;  // a sweep's pending jobs in id order: Alices before their Bobs
    loads[k].waiting--;
    if (!runs_.empty() && RanLocked(job, worker)) continue;
    picked.push_back(job);
    loads[k].leased++;
  }
  return picked;
}

absl::StatusOr<std::vector<Lease>> Scheduler::TryLease(const std::string& worker_id, int max_jobs) {
  absl::MutexLock lock(&mu_);
  auto wit = workers_.find(worker_id);
  if (wit == workers_.end())
    return absl::NotFoundError(Cat("unknown worker ", worker_id, ": register again"));
  if (wit->second.leaving) return absl::FailedPreconditionError(Cat("worker ", worker_id, " is stopping"));
  if (!damaged_.ok()) return damaged_;
  if (wit->second.row.quarantined_ms != 0) {
    return absl::FailedPreconditionError(Cat("worker ", worker_id, " is quarantined (",
                                             wit->second.row.quarantine_reason,
                                             "): it is leased nothing until an admin clears it"));
  }
  const int64_t now = Now();
  wit->second.row.last_seen_ms = now;
  const std::vector<int64_t> picked =
      PickJobsLocked(FairShare(max_jobs, ShareInputsLocked(wit->second, now)), worker_id);
  if (picked.empty()) return std::vector<Lease>();
  std::vector<Lease> out;
  std::vector<JobRow> rows;
  ASSIGN_OR_RETURN(std::vector<std::string> configs, store_->GetJobConfigs(picked));
  for (size_t k = 0; k < picked.size(); ++k) {
    Job& job = jobs_.at(picked[k]);
    // Unguessable, so that a result cannot name a lease it was not given.
    Lease lease{job.row.id, RandomId(), std::move(configs[k]), job.row.key, {}};
    if (job.row.role != Role::kAlice) {
      ASSIGN_OR_RETURN(lease.alice_policy, AlicePolicyOfLocked(job));
    }
    RememberLease(job);
    JobRow r = job.row;
    r.state = JobState::kLeased;
    r.lease_id = lease.lease_id;
    r.worker = worker_id;
    r.lease_expiry_ms = now + options_.lease_ms;
    r.updated_ms = now;
    rows.push_back(std::move(r));
    out.push_back(std::move(lease));
  }
  for (auto& r : rows) {
    const int64_t id = r.id;
    SetJobLocked(jobs_.at(id), std::move(r));
    MarkDirtyLocked(id, now);  // written behind, with the next batch or tick
  }
  // The last waiting job is out: the journal is folded into the database while the last
  // jobs run, so that the checkpoint at the end of the work has only their results to
  // copy. At most once a second, for work that trickles in (a Bob or two per Alice).
  if (now - drained_checkpoint_ms_ >= 1000 && with_pending_.empty()) {
    drained_checkpoint_ms_ = now;
    store_->CheckpointSoon(false);
  }
  return out;
}

}  // namespace tells
