// Scheduler: verification by replication (scheduler.h). Jobs are bit-identical on any
// worker, so two honest runs of a job give the same digest. A job chosen for it is
// recorded only once two runs on different workers agree: its first result runs it
// again elsewhere; a disagreement runs it a third time, and the majority is recorded
// while the worker it outvoted is quarantined. Without a majority after kMaxRuns runs
// the job fails.
#include <algorithm>
#include <cstdlib>

#include "common/base/sha256.h"
#include "common/base/strings.h"
#include "server/scheduler.h"

namespace tells {
namespace {

constexpr size_t kMaxRuns = 5;

// A uniform draw in [0, 1) from a job's key and the seed: 52 bits of their SHA-256.
double DrawOf(const std::string& seed, const std::string& key) {
  const std::string h = Sha256Hex(seed, key);
  return static_cast<double>(std::strtoull(h.substr(0, 13).c_str(), nullptr, 16)) /
         static_cast<double>(1ull << 52);
}

}  // namespace

bool Scheduler::ChosenForVerifying(const JobRow& row) const {
  return options_.verify_fraction > 0 && DrawOf(options_.verify_seed, row.key) < options_.verify_fraction;
}

bool Scheduler::RanLocked(int64_t job, const std::string& worker) const {
  auto it = runs_.find(job);
  if (it == runs_.end()) return false;
  return std::any_of(it->second.begin(), it->second.end(), [&](const Run& r) { return r.worker == worker; });
}

Scheduler::Verdict Scheduler::VerifyLocked(const Job& job, const Completion& c, size_t* winner,
                                           std::vector<std::string>* outvoted) {
  if (RanLocked(job.row.id, c.worker_id)) return Verdict::kDuplicate;
  std::vector<const Run*> runs;
  if (auto it = runs_.find(job.row.id); it != runs_.end()) {
    for (const Run& r : it->second) runs.push_back(&r);
  }
  const Run mine{c.worker_id, c.result};
  runs.push_back(&mine);
  if (runs.size() < 2) return Verdict::kRunAgain;
  for (size_t i = 0; i < runs.size(); ++i) {
    const auto agree = std::count_if(
        runs.begin(), runs.end(), [&](const Run* r) { return r->result.digest == runs[i]->result.digest; });
    if (agree < 2) continue;
    *winner = i;
    for (const Run* r : runs) {
      if (r->result.digest != runs[i]->result.digest) outvoted->push_back(r->worker);
    }
    return Verdict::kRecord;
  }
  return runs.size() >= kMaxRuns ? Verdict::kNoAgreement : Verdict::kRunAgain;
}

Scheduler::Settled Scheduler::VerifyIntoBatchLocked(const Job& job, Completion& c, int64_t now,
                                                    Batch* batch) {
  size_t winner = 0;
  std::vector<std::string> outvoted;
  const Verdict verdict = VerifyLocked(job, c, &winner, &outvoted);
  const int64_t id = job.row.id;
  if (verdict == Verdict::kDuplicate) return Settled::kDropped;
  if (verdict == Verdict::kRecord) {
    const std::vector<Run>& earlier = runs_[id];
    if (winner < earlier.size())
      c.result = earlier[winner].result;  // an earlier run's bytes, the same digest
    for (const std::string& w : outvoted) {
      staged_quarantine_[w] = Cat("its result for job ", id, " disagreed with two other workers'");
      verify_events_.push_back(
          Cat("worker ", w, " quarantined: its result for job ", id, " was outvoted by two other workers'"));
    }
    verify_events_.push_back(Cat("job ", id, " verified: ", earlier.size() + 1 - outvoted.size(),
                                 " workers' runs agree (digest ", c.result.digest.substr(0, 12), ")"));
    RecordLocked(job, c, /*verified=*/true, now, batch);
    return Settled::kRecorded;
  }
  JobRow row = job.row;
  row.updated_ms = now;
  row.worker.clear();  // its result is in; a late one of the same lease is a duplicate
  if (verdict == Verdict::kNoAgreement) {
    row.state = JobState::kFailed;
    row.error = Cat("verification: ", kMaxRuns, " runs on different workers gave no two equal results");
    verify_events_.push_back(Cat("job ", id, " failed: ", row.error));
  } else {
    row.state = JobState::kPending;
    const size_t run = runs_[id].size() + 1;
    verify_events_.push_back(
        run == 1 ? Cat("job ", id, ": first run by ", c.worker_id, "; runs again to verify it")
                 : Cat("job ", id, ": run ", run, " by ", c.worker_id,
                       " disagrees; runs again on another worker"));
    staged_runs_.emplace_back(id, Run{c.worker_id, std::move(c.result)});
  }
  batch->jobs.push_back(std::move(row));
  return Settled::kNotRecorded;
}

std::vector<std::string> Scheduler::TakeVerifyEvents() {
  absl::MutexLock lock(&mu_);
  std::vector<std::string> out;
  out.swap(verify_events_);
  return out;
}

absl::StatusOr<WorkerInfo> Scheduler::ClearQuarantine(const std::string& worker_id) {
  absl::MutexLock lock(&mu_);
  auto it = workers_.find(worker_id);
  if (it == workers_.end()) return absl::NotFoundError(Cat("no worker ", worker_id, " is tracked"));
  if (it->second.row.quarantined_ms == 0) {
    return absl::FailedPreconditionError(Cat("worker ", worker_id, " is not quarantined"));
  }
  Batch batch;
  batch.workers.push_back(it->second.row);
  batch.workers.back().quarantined_ms = 0;
  batch.workers.back().quarantine_reason.clear();
  if (auto st = ApplyLocked(batch); !st.ok()) return st;
  it->second.row = batch.workers.back();
  return WorkerInfo{it->second.row, static_cast<int>(it->second.running.size()), WorkerState::kAlive};
}

}  // namespace tells
