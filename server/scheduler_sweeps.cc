// Scheduler: sweeps, their jobs and what they produced (scheduler.h).
#include <algorithm>

#include "common/base/status.h"
#include "common/base/strings.h"
#include "common/job/job.h"
#include "common/job/result.h"
#include "server/scheduler.h"

namespace tells {

namespace {

constexpr size_t kMaxDocuments = 64;  // sweeps in one file

std::string RequestKey(const Submission& in) { return Cat(in.owner, "\n", in.request_id); }

}  // namespace

absl::Status Scheduler::SweepBatchLocked(SweepPlan& plan, const std::string& yaml, const Submission& in,
                                         int64_t sweep_id, int64_t first_job, int64_t now, Batch* batch) {
  SweepRow sweep{sweep_id, plan.name, in.source, yaml,         in.priority != 0 ? in.priority : plan.priority,
                 false,    now,       in.owner,  in.request_id};
  batch->sweeps.push_back(std::move(sweep));
  std::vector<std::string> keys;
  keys.reserve(plan.alices.size());
  for (const auto& a : plan.alices) keys.push_back(a.key);
  ASSIGN_OR_RETURN(const std::vector<bool> stored, store_->HasResults(keys));  // results to reuse
  batch->jobs.reserve(batch->jobs.size() + plan.size());
  int64_t next = first_job;
  auto row = [&](Role role, std::string config) {
    JobRow r;
    r.id = next++;
    r.sweep_id = sweep_id;
    r.role = role;
    r.config_json = std::move(config);
    r.updated_ms = now;
    return r;
  };
  for (size_t k = 0; k < plan.alices.size(); ++k) {
    JobRow r = row(Role::kAlice, std::move(plan.alices[k].config_json));
    r.key = plan.alices[k].key;
    if (stored[k]) {
      r.state = JobState::kDone;
      r.reused = true;
    }
    batch->jobs.push_back(std::move(r));
  }
  for (Role role : {Role::kBob, Role::kObserver}) {
    for (auto& b : role == Role::kBob ? plan.bobs : plan.observers) {
      JobRow r = row(role, std::move(b.config_json));
      r.alice_job = first_job + static_cast<int64_t>(b.alice);
      r.state = JobState::kBlocked;
      batch->jobs.push_back(std::move(r));
    }
  }
  plan = SweepPlan();  // its documents were moved into the batch; the rest goes now
  return absl::OkStatus();
}

void Scheduler::AddJobsLocked(std::vector<JobRow>& rows) {
  jobs_.reserve(jobs_.size() + rows.size());
  for (auto& r : rows) {
    std::string().swap(r.config_json);  // lives in the store only (clear() would keep the buffer)
    sweeps_.at(r.sweep_id).jobs.push_back(r.id);
    if (r.alice_job != 0) bobs_of_[r.alice_job].push_back(r.id);
    next_job_id_ = std::max(next_job_id_, r.id + 1);
    Job& job = jobs_[r.id];
    SetJobLocked(job, std::move(r));  // only the ids of the rows are read after this
  }
}

absl::Status Scheduler::ResolveReadyBobsLocked(const std::vector<int64_t>& bobs, int64_t now) {
  Batch unblock;
  for (int64_t id : bobs) {
    const Job& bob = jobs_.at(id);
    if (jobs_.at(bob.row.alice_job).row.state != JobState::kDone) continue;
    ASSIGN_OR_RETURN(JobRow r, ResolveBobLocked(bob, now));
    unblock.jobs.push_back(std::move(r));
  }
  RETURN_IF_ERROR(ApplyLocked(unblock));
  for (const auto& r : unblock.jobs) SetJobLocked(jobs_.at(r.id), r);
  return absl::OkStatus();
}

std::optional<Submitted> Scheduler::RetriedLocked(const Submission& in) {
  if (in.request_id.empty()) return std::nullopt;
  auto it = by_request_.find(RequestKey(in));
  if (it == by_request_.end()) return std::nullopt;
  Submitted out{{}, true};
  for (int64_t id : it->second) out.sweeps.push_back(InfoLocked(sweeps_.at(id)));
  return out;
}

absl::StatusOr<Submitted> Scheduler::Submit(const Submission& in) {
  {
    absl::MutexLock lock(&mu_);
    if (auto again = RetriedLocked(in)) return *std::move(again);
  }
  // Every document is expanded, outside the lock, before anything is stored.
  const std::vector<std::string> docs = SweepDocuments(in.yaml);
  if (docs.empty()) return absl::InvalidArgumentError(Cat(in.source, ": no sweep in the file"));
  if (docs.size() > kMaxDocuments) {
    return absl::InvalidArgumentError(Cat(in.source, ": ", docs.size(), " sweeps, at most ", kMaxDocuments));
  }
  SweepLimits limits = options_.limits;
  limits.deadline = in.deadline;
  std::vector<SweepPlan> plans;
  size_t all_jobs = 0;
  for (const std::string& doc : docs) {
    ASSIGN_OR_RETURN(SweepPlan plan, ExpandSweep(doc, in.source, in.files, limits));
    all_jobs += plan.size();
    if (all_jobs > limits.max_jobs) {
      return absl::InvalidArgumentError(
          Cat(in.source, ": its sweeps expand to more than the limit of ", limits.max_jobs, " jobs in all"));
    }
    plans.push_back(std::move(plan));
  }
  std::vector<int64_t> ids;
  {
    absl::MutexLock lock(&mu_);
    if (auto again = RetriedLocked(in)) return *std::move(again);  // it came in meanwhile
    if (absl::Now() >= in.deadline) {
      return absl::DeadlineExceededError(Cat(in.source, ": the call's deadline passed; nothing was stored"));
    }
    const int64_t now = Now();
    Batch batch;
    int64_t next_job = next_job_id_;
    for (size_t k = 0; k < plans.size(); ++k) {
      const int64_t jobs = static_cast<int64_t>(plans[k].size());
      ids.push_back(next_sweep_id_ + static_cast<int64_t>(k));
      RETURN_IF_ERROR(SweepBatchLocked(plans[k], docs[k], in, ids.back(), next_job, now, &batch));
      next_job += jobs;
    }
    // The sweeps are committed, in one write, before Bobs of reused Alices are resolved:
    // they need the Alices in memory.
    RETURN_IF_ERROR(ApplyLocked(batch));
    next_sweep_id_ = ids.back() + 1;
    for (const SweepRow& row : batch.sweeps) {
      Sweep sweep;
      sweep.row = row;
      sweeps_.emplace(row.id, std::move(sweep));
    }
    if (!in.request_id.empty()) by_request_[RequestKey(in)] = ids;
    std::vector<int64_t> bobs;
    for (const auto& r : batch.jobs) {
      if (r.role != Role::kAlice) bobs.push_back(r.id);
    }
    AddJobsLocked(batch.jobs);
    // Bobs of Alices that were already done: keyed now, reusing their results too.
    RETURN_IF_ERROR(ResolveReadyBobsLocked(bobs, now));
  }
  Notify();
  absl::MutexLock lock(&mu_);
  Submitted out;
  for (int64_t id : ids) out.sweeps.push_back(InfoLocked(sweeps_.at(id)));
  return out;
}

absl::StatusOr<SweepInfo> Scheduler::Submit(const std::string& yaml, const std::string& source,
                                            int32_t priority,
                                            const std::map<std::string, std::string>& files) {
  Submission in{yaml, source, priority, files, "", "", absl::InfiniteFuture()};
  ASSIGN_OR_RETURN(Submitted out, Submit(in));
  return out.sweeps.front();
}

std::vector<SweepInfo> Scheduler::List() {
  absl::MutexLock lock(&mu_);
  std::vector<SweepInfo> out;
  for (const auto& [id, s] : sweeps_) out.push_back(InfoLocked(s));
  return out;
}

absl::StatusOr<SweepInfo> Scheduler::GetSweep(int64_t id, const std::string& name) {
  absl::MutexLock lock(&mu_);
  const Sweep* s = FindSweepLocked(id, name);
  if (s == nullptr) {
    return absl::NotFoundError(id ? Cat("no sweep ", id) : Cat("no sweep named '", name, "'"));
  }
  return InfoLocked(*s);
}

absl::StatusOr<std::vector<JobInfo>> Scheduler::Jobs(int64_t sweep_id, bool with_metrics, int64_t after_job,
                                                     size_t max_jobs, bool* more) {
  // The page's rows are copied under the lock; the documents and metrics are read from the
  // store after it, so a client reading a big page does not hold up leases and
  // completions. A job's metrics are attached only if its copied row is done, and a done
  // job's result was stored before its row changed: the page is as of the copy.
  std::vector<JobInfo> out;
  {
    absl::MutexLock lock(&mu_);
    auto it = sweeps_.find(sweep_id);
    if (it == sweeps_.end()) return absl::NotFoundError(Cat("no sweep ", sweep_id));
    // The page: the smallest ids after after_job (a sweep's jobs are in id order).
    const std::vector<int64_t>& all = it->second.jobs;
    const auto from = std::upper_bound(all.begin(), all.end(), after_job);
    const size_t left = static_cast<size_t>(all.end() - from);
    if (more != nullptr) *more = left > max_jobs;
    const size_t n = std::min(left, max_jobs);
    out.reserve(n);
    for (auto id = from; id != from + static_cast<std::ptrdiff_t>(n); ++id) {
      const Job& j = jobs_.at(*id);
      out.push_back(JobInfo{j.row, j.progress, {}});
    }
  }
  if (out.empty()) return out;
  const int64_t first = out.front().row.id;
  const int64_t last = out.back().row.id;
  auto configs = store_->GetSweepJobConfigs(sweep_id, first, last);
  if (!configs.ok()) return configs.status();
  std::map<std::string, std::map<std::string, double>> metrics;
  if (with_metrics) {
    auto m = store_->GetSweepMetrics(sweep_id, first, last);
    if (!m.ok()) return m.status();
    metrics = *std::move(m);
  }
  // Jobs may share a key: each takes a copy of its metrics but the last, which takes them.
  std::unordered_map<std::string_view, size_t> last_use;
  for (size_t i = 0; i < out.size(); ++i) {
    if (out[i].row.state == JobState::kDone) last_use[out[i].row.key] = i;
  }
  for (size_t i = 0; i < out.size(); ++i) {
    JobInfo& info = out[i];
    info.row.config_json = std::move((*configs)[info.row.id]);
    if (info.row.state != JobState::kDone) continue;
    auto m = metrics.find(info.row.key);
    if (m == metrics.end()) continue;
    if (last_use[info.row.key] == i) {
      info.metrics = std::move(m->second);
      metrics.erase(m);
    } else {
      info.metrics = m->second;
    }
  }
  return out;
}

absl::StatusOr<int64_t> Scheduler::Cancel(int64_t sweep_id) {
  int64_t n = 0;
  {
    absl::MutexLock lock(&mu_);
    auto it = sweeps_.find(sweep_id);
    if (it == sweeps_.end()) return absl::NotFoundError(Cat("no sweep ", sweep_id));
    Sweep& s = it->second;
    Batch batch;
    SweepRow sr = s.row;
    sr.cancelled = true;
    batch.sweeps.push_back(sr);
    const int64_t now = Now();
    for (int64_t id : s.jobs) {
      const Job& j = jobs_.at(id);
      if (IsTerminal(j.row.state)) continue;
      JobRow r = j.row;
      r.state = JobState::kCancelled;
      r.updated_ms = now;
      batch.jobs.push_back(std::move(r));
    }
    if (auto st = ApplyLocked(batch); !st.ok()) return st;
    s.row = sr;
    for (const auto& r : batch.jobs) SetJobLocked(jobs_.at(r.id), r);
    n = static_cast<int64_t>(batch.jobs.size());
  }
  return n;
}

absl::StatusOr<std::string> Scheduler::Curves(int64_t job_id) {
  absl::MutexLock lock(&mu_);
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) return absl::NotFoundError(Cat("no job ", job_id));
  if (it->second.row.state != JobState::kDone) {
    return absl::FailedPreconditionError(Cat("job ", job_id, " is ", JobStateName(it->second.row.state)));
  }
  auto r = store_->GetResult(it->second.row.key);
  if (!r.ok()) return r.status();
  if (!r->has_value()) return absl::DataLossError(Cat("job ", job_id, ": result missing"));
  return (*r)->curves;
}

absl::StatusOr<std::string> Scheduler::AlicePolicyDigestLocked(const Job& alice) {
  auto r = store_->GetResult(alice.row.key);
  if (!r.ok()) return r.status();
  if (!r->has_value() || (*r)->policy_digest.empty()) {
    return absl::DataLossError(Cat("alice job ", alice.row.id, ": result or policy missing"));
  }
  return (*r)->policy_digest;
}

absl::StatusOr<std::string> Scheduler::Policy(int64_t job_id) {
  absl::MutexLock lock(&mu_);
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) return absl::NotFoundError(Cat("no job ", job_id));
  const Job& j = it->second;
  if (j.row.role != Role::kAlice) {
    return absl::InvalidArgumentError(Cat("job ", job_id, " is ",
                                          j.row.role == Role::kBob ? "a bob" : "an observer",
                                          "; policies are Alice's"));
  }
  if (j.row.state != JobState::kDone) {
    return absl::FailedPreconditionError(Cat("job ", job_id, " is ", JobStateName(j.row.state)));
  }
  auto digest = AlicePolicyDigestLocked(j);
  if (!digest.ok()) return digest.status();
  auto p = store_->GetPolicy(*digest);
  if (!p.ok()) return p.status();
  if (!p->has_value()) return absl::DataLossError(Cat("policy ", *digest, " missing"));
  return **p;
}

absl::StatusOr<std::string> Scheduler::AlicePolicyOfLocked(const Job& bob) {
  ASSIGN_OR_RETURN(const std::string digest, AlicePolicyDigestLocked(jobs_.at(bob.row.alice_job)));
  ASSIGN_OR_RETURN(std::optional<std::string> stored, store_->GetPolicy(digest));
  if (!stored.has_value()) return absl::DataLossError(Cat("policy ", digest, " missing"));
  return *std::move(stored);
}

absl::StatusOr<JobRow> Scheduler::ResolveBobLocked(const Job& bob, int64_t now) {
  ASSIGN_OR_RETURN(const std::string stored, AlicePolicyOfLocked(bob));
  v1::Policy policy;
  if (!policy.ParseFromString(stored))
    return absl::DataLossError(Cat("job ", bob.row.id, ": his Alice's policy is unreadable"));
  ASSIGN_OR_RETURN(const std::string config, store_->GetJobConfig(bob.row.id));
  const AlicePolicy given = PolicyOf(policy);
  ASSIGN_OR_RETURN(const JobSpec spec, ParseJobText(config, Cat("job ", bob.row.id), ".", &given));
  JobRow r = bob.row;
  r.key = spec.key;
  auto cached = store_->HasResult(r.key);
  if (!cached.ok()) return cached.status();
  r.state = *cached ? JobState::kDone : JobState::kPending;
  r.reused = *cached;
  r.updated_ms = now;
  return r;
}

}  // namespace tells
