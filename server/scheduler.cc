#include "server/scheduler.h"

#include <algorithm>
#include <chrono>
#include <random>

#include "common/base/process.h"
#include "common/base/sha256.h"
#include "common/base/status.h"
#include "common/base/strings.h"
#include "common/job/job.h"
#include "common/job/result.h"
#include "nlohmann/json.hpp"

namespace tells {
namespace {

using json = nlohmann::json;
using ojson = nlohmann::ordered_json;

int64_t SystemNowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

absl::Status NotFound(const char* what, int64_t id) { return absl::NotFoundError(Cat("no ", what, " ", id)); }

}  // namespace

absl::StatusOr<std::unique_ptr<Scheduler>> Scheduler::Create(Store* store, SchedulerOptions options) {
  if (!options.now_ms) options.now_ms = SystemNowMs;
  std::unique_ptr<Scheduler> s(new Scheduler(store, std::move(options)));
  if (auto st = s->Load(); !st.ok()) return st;
  return s;
}

absl::Status Scheduler::Load() {
  auto snap = store_->Load();
  if (!snap.ok()) return snap.status();
  const int64_t now = Now();
  for (auto& r : snap->sweeps) {
    next_sweep_id_ = std::max(next_sweep_id_, r.id + 1);
    Sweep s;
    s.row = std::move(r);
    sweeps_.emplace(s.row.id, std::move(s));
  }
  for (auto& r : snap->jobs) {
    next_job_id_ = std::max(next_job_id_, r.id + 1);
    next_lease_id_ = std::max(next_lease_id_, r.lease_id + 1);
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
    jobs_.emplace(id, Job{std::move(r), 0.0});
  }
  // Leases handed out but not yet written before a crash must not be reused.
  next_lease_id_ = std::max(next_lease_id_, now * 1000);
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
  std::lock_guard lock(mu_);
  on_pending_ = std::move(f);
}

void Scheduler::Notify() {
  std::function<void()> f;
  {
    std::lock_guard lock(mu_);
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
    return st;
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

absl::StatusOr<SweepInfo> Scheduler::Submit(const std::string& yaml, const std::string& source,
                                            int32_t priority,
                                            const std::map<std::string, std::string>& files) {
  auto plan = ExpandSweep(yaml, source, files, options_.limits);
  if (!plan.ok()) return plan.status();
  int64_t sweep_id = 0;
  {
    std::lock_guard lock(mu_);
    const int64_t now = Now();
    Batch batch;
    SweepRow sweep{next_sweep_id_, plan->name, source, yaml, priority != 0 ? priority : plan->priority,
                   false,          now};
    batch.sweeps.push_back(sweep);
    batch.jobs.reserve(plan->size());
    int64_t next = next_job_id_;
    std::vector<int64_t> alice_ids;
    std::vector<std::string> keys;
    keys.reserve(plan->alices.size());
    for (const auto& a : plan->alices) keys.push_back(a.key);
    auto stored = store_->HasResults(keys);  // results to reuse
    if (!stored.ok()) return stored.status();
    std::vector<std::string>().swap(keys);
    size_t k = 0;
    for (auto& a : plan->alices) {
      JobRow r;
      r.id = next++;
      r.sweep_id = sweep.id;
      r.role = Role::kAlice;
      r.config_json = std::move(a.config_json);
      r.key = a.key;
      r.updated_ms = now;
      if ((*stored)[k++]) {
        r.state = JobState::kDone;
        r.reused = true;
      }
      alice_ids.push_back(r.id);
      batch.jobs.push_back(std::move(r));
    }
    std::vector<size_t> bob_rows;
    for (auto& b : plan->bobs) {
      JobRow r;
      r.id = next++;
      r.sweep_id = sweep.id;
      r.role = Role::kBob;
      r.alice_job = alice_ids[b.alice];
      r.config_json = std::move(b.config_json);
      r.state = JobState::kBlocked;
      r.updated_ms = now;
      bob_rows.push_back(batch.jobs.size());
      batch.jobs.push_back(std::move(r));
    }
    *plan = SweepPlan();  // its documents were moved into the batch; the rest goes now
    // Commit the sweep before resolving Bobs of reused Alices: they need the Alices in memory.
    if (auto st = ApplyLocked(batch); !st.ok()) return st;
    next_sweep_id_ = sweep.id + 1;
    next_job_id_ = next;
    Sweep s;
    s.row = sweep;
    sweeps_.emplace(sweep.id, std::move(s));
    jobs_.reserve(jobs_.size() + batch.jobs.size());
    for (auto& r : batch.jobs) {
      std::string().swap(r.config_json);  // lives in the store only (clear() would keep the buffer)
      sweeps_.at(sweep.id).jobs.push_back(r.id);
      if (r.alice_job != 0) bobs_of_[r.alice_job].push_back(r.id);
      Job& j = jobs_[r.id];
      SetJobLocked(j, std::move(r));  // only the ids of the batch's rows are read after this
    }
    // Bobs of Alices that were already done: key them now, reusing their results too.
    Batch unblock;
    for (size_t i : bob_rows) {
      Job& bob = jobs_.at(batch.jobs[i].id);
      if (jobs_.at(bob.row.alice_job).row.state != JobState::kDone) continue;
      auto r = ResolveBobLocked(bob, now);
      if (!r.ok()) return r.status();
      unblock.jobs.push_back(*std::move(r));
    }
    if (auto st = ApplyLocked(unblock); !st.ok()) return st;
    for (const auto& r : unblock.jobs) SetJobLocked(jobs_.at(r.id), r);
    sweep_id = sweep.id;
  }
  Notify();
  std::lock_guard lock(mu_);
  return InfoLocked(sweeps_.at(sweep_id));
}

std::vector<SweepInfo> Scheduler::List() {
  std::lock_guard lock(mu_);
  std::vector<SweepInfo> out;
  for (const auto& [id, s] : sweeps_) out.push_back(InfoLocked(s));
  return out;
}

absl::StatusOr<SweepInfo> Scheduler::GetSweep(int64_t id, const std::string& name) {
  std::lock_guard lock(mu_);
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
    std::lock_guard lock(mu_);
    auto it = sweeps_.find(sweep_id);
    if (it == sweeps_.end()) return NotFound("sweep", sweep_id);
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
    std::lock_guard lock(mu_);
    auto it = sweeps_.find(sweep_id);
    if (it == sweeps_.end()) return NotFound("sweep", sweep_id);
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
  std::lock_guard lock(mu_);
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) return NotFound("job", job_id);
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
  std::lock_guard lock(mu_);
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) return NotFound("job", job_id);
  const Job& j = it->second;
  if (j.row.role != Role::kAlice)
    return absl::InvalidArgumentError(Cat("job ", job_id, " is a bob; policies are Alice's"));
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
  std::lock_guard lock(mu_);
  const int64_t now = Now();
  auto tracked = [&](const Worker& w) {
    const WorkerState state = w.leaving            ? WorkerState::kGone
                              : LostLocked(w, now) ? WorkerState::kLost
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
  std::lock_guard lock(mu_);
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

absl::Status Scheduler::Backup(const std::string& path) { return store_->Backup(path); }

absl::StatusOr<Registration> Scheduler::Register(const std::string& name, int32_t slots) {
  std::lock_guard lock(mu_);
  const int64_t now = Now();
  WorkerRow w;
  w.id = Cat(name.empty() ? "worker" : name, "-", next_worker_);
  w.name = name;
  w.slots = slots;
  w.registered_ms = now;
  w.last_seen_ms = now;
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
  Registration out{w.id, options_.heartbeat_ms, options_.lease_ms, std::nullopt};
  if (batch.workers.size() > 1) {
    out.forgotten = batch.workers[1];
    workers_.erase(batch.workers[1].id);
  }
  workers_[w.id].row = w;
  return out;
}

absl::StatusOr<std::pair<std::string, std::string>> Scheduler::BobPolicyAndKeyLocked(const Job& bob) {
  const Job& alice = jobs_.at(bob.row.alice_job);
  ASSIGN_OR_RETURN(const std::string digest, AlicePolicyDigestLocked(alice));
  ASSIGN_OR_RETURN(std::optional<std::string> stored, store_->GetPolicy(digest));
  v1::Policy policy;
  if (!stored.has_value() || !policy.ParseFromString(*stored)) {
    return absl::DataLossError(Cat("policy ", digest, " missing or unreadable"));
  }
  ASSIGN_OR_RETURN(const std::string config, store_->GetJobConfig(bob.row.id));
  const AlicePolicy given = PolicyOf(policy);
  ASSIGN_OR_RETURN(const JobSpec spec, ParseJobText(config, Cat("job ", bob.row.id), ".", &given));
  return std::make_pair(*std::move(stored), spec.key);
}

absl::StatusOr<JobRow> Scheduler::ResolveBobLocked(const Job& bob, int64_t now) {
  auto doc = BobPolicyAndKeyLocked(bob);
  if (!doc.ok()) return doc.status();
  JobRow r = bob.row;
  r.key = doc->second;
  auto cached = store_->HasResult(r.key);
  if (!cached.ok()) return cached.status();
  r.state = *cached ? JobState::kDone : JobState::kPending;
  r.reused = *cached;
  r.updated_ms = now;
  return r;
}

absl::StatusOr<std::vector<Lease>> Scheduler::TryLease(const std::string& worker_id, int max_jobs) {
  std::lock_guard lock(mu_);
  auto wit = workers_.find(worker_id);
  if (wit == workers_.end())
    return absl::NotFoundError(Cat("unknown worker ", worker_id, ": register again"));
  if (wit->second.leaving) return absl::FailedPreconditionError(Cat("worker ", worker_id, " is stopping"));
  const int64_t now = Now();
  wit->second.row.last_seen_ms = now;
  // Near the end of the work no worker holds more than its share (by slots, among the
  // workers seen within a lease period) of what is left, pending or leased to them, so
  // that none sits idle while another still has a queue of the last jobs.
  int64_t left = 0;
  for (int64_t id : with_pending_) {
    const Sweep& s = sweeps_.at(id);
    if (!s.row.cancelled) left += static_cast<int64_t>(s.pending.size());
  }
  auto live = [&](const Worker& w) { return !w.leaving && now - w.row.last_seen_ms <= options_.lease_ms; };
  int64_t live_slots = 0;
  for (const auto& [id, w] : workers_) {
    if (live(w)) live_slots += w.row.slots;
  }
  int64_t mine = 0;
  for (int64_t id : leased_) {
    const std::string& holder = jobs_.at(id).row.worker;
    if (holder == worker_id) ++mine;
    auto h = workers_.find(holder);
    if (h != workers_.end() && live(h->second)) ++left;
  }
  const int64_t slots = std::max<int64_t>(1, wit->second.row.slots);
  live_slots = std::max(live_slots, slots);
  const int64_t share = (left * slots + live_slots - 1) / live_slots - mine;
  max_jobs = static_cast<int>(std::min<int64_t>(max_jobs, std::max<int64_t>(mine == 0 ? 1 : 0, share)));
  std::vector<Lease> out;
  Batch batch;
  std::vector<int64_t> taken;
  std::map<int64_t, int64_t> extra_leased;  // sweep -> leases taken in this call
  while (static_cast<int>(out.size()) < max_jobs) {
    // Highest priority first; among equals, the sweep with the fewest running jobs, then the oldest.
    Sweep* best = nullptr;
    for (int64_t id : with_pending_) {
      Sweep& s = sweeps_.at(id);
      if (s.row.cancelled) continue;
      bool any = false;
      for (int64_t j : s.pending) {
        if (std::find(taken.begin(), taken.end(), j) == taken.end()) {
          any = true;
          break;
        }
      }
      if (!any) continue;
      if (best == nullptr || s.row.priority > best->row.priority ||
          (s.row.priority == best->row.priority &&
           s.leased + extra_leased[id] < best->leased + extra_leased[best->row.id])) {
        best = &s;
      }
    }
    if (best == nullptr) break;
    int64_t job_id = 0;
    for (int64_t j : best->pending) {
      if (std::find(taken.begin(), taken.end(), j) == taken.end()) {
        job_id = j;
        break;
      }
    }
    taken.push_back(job_id);
    extra_leased[best->row.id]++;
    Job& job = jobs_.at(job_id);
    Lease lease;
    lease.job_id = job_id;
    lease.lease_id = next_lease_id_++;
    lease.key = job.row.key;
    if (job.row.role == Role::kBob) {
      auto policy = BobPolicyAndKeyLocked(job);
      if (!policy.ok()) return policy.status();
      lease.alice_policy = std::move(policy->first);
    }
    JobRow r = job.row;
    r.state = JobState::kLeased;
    r.lease_id = lease.lease_id;
    r.worker = worker_id;
    r.lease_expiry_ms = now + options_.lease_ms;
    r.updated_ms = now;
    batch.jobs.push_back(std::move(r));
    out.push_back(std::move(lease));
  }
  if (!out.empty()) {
    auto configs = store_->GetJobConfigs(taken);
    if (!configs.ok()) return configs.status();
    for (size_t k = 0; k < out.size(); ++k) out[k].job_json = std::move((*configs)[k]);
  }
  for (const auto& r : batch.jobs) {
    SetJobLocked(jobs_.at(r.id), r);
    MarkDirtyLocked(r.id, now);  // written behind, with the next batch or tick
  }
  // The last waiting job is out: the journal is folded into the database while the last
  // jobs run, so that the checkpoint at the end of the work (Complete) has only their
  // results to copy and a coordinator stopped then does not wait for a long one. At most
  // once a second, for work that trickles in (a Bob or two per finished Alice).
  if (!out.empty() && now - drained_checkpoint_ms_ >= 1000 && NothingPendingLocked()) {
    drained_checkpoint_ms_ = now;
    store_->CheckpointSoon(false);
  }
  return out;
}

bool Scheduler::NothingPendingLocked() const { return with_pending_.empty(); }

size_t Scheduler::LeasedJobs() {
  std::lock_guard lock(mu_);
  return leased_.size();
}

bool Scheduler::Leaving(const std::string& worker_id) {
  {
    std::lock_guard lock(mu_);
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
    std::lock_guard lock(mu_);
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
      // This very lease was given back (Fail clears the worker and keeps the lease id): the
      // heartbeat was sent before the hand-back or the failure and arrived after it.
      // Re-attaching would leave the job leased to a worker that no longer runs it until
      // the lease expired; it is cancelled below instead.
      const bool given_back =
          job.row.state == JobState::kPending && job.row.worker.empty() && job.row.lease_id == r.lease_id;
      if (job.row.state == JobState::kLeased && job.row.lease_id == r.lease_id &&
          job.row.worker == worker_id) {
        job.row.lease_expiry_ms = now + options_.lease_ms;  // renewal lives in memory only
        job.progress = std::clamp(r.fraction, 0.0, 1.0);
      } else if (job.row.state == JobState::kPending && !given_back) {
        // Its lease expired while the worker was unreachable, or was lost in a coordinator
        // crash before it was written; the worker is still running it: re-attach.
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

std::vector<absl::StatusOr<bool>> Scheduler::CompleteGroup(std::vector<Completion> group) {
  std::vector<absl::StatusOr<bool>> out(group.size(), false);
  bool unblocked_any = false;
  {
    std::lock_guard lock(mu_);
    const int64_t now = Now();
    Batch batch;
    std::vector<size_t> accepted;                 // indexes into group; batch.jobs[k] is accepted[k]'s row
    std::map<std::string, int64_t> completed_by;  // worker id -> completions in this group
    std::set<int64_t> in_group;
    for (size_t i = 0; i < group.size(); ++i) {
      Completion& c = group[i];
      auto it = jobs_.find(c.job_id);
      if (it == jobs_.end()) {
        out[i] = NotFound("job", c.job_id);
        continue;
      }
      Job& job = it->second;
      auto wit = workers_.find(c.worker_id);
      if (wit != workers_.end()) wit->second.row.last_seen_ms = now;
      // First valid completion wins: a job already finished (or cancelled) drops it.
      if (IsTerminal(job.row.state) || in_group.count(c.job_id) > 0) continue;
      if (job.row.state == JobState::kBlocked) {
        out[i] = absl::FailedPreconditionError(Cat("job ", c.job_id, " was never leased"));
        continue;
      }
      if (c.result.key != job.row.key) {
        out[i] = absl::InvalidArgumentError(
            Cat("job ", c.job_id, ": result key ", c.result.key, " is not the job's key ", job.row.key));
        continue;
      }
      if (c.result.policy.empty() != (job.row.role == Role::kBob)) {
        out[i] = absl::InvalidArgumentError(Cat("job ", c.job_id, ": ",
                                                job.row.role == Role::kBob
                                                    ? "a Bob's result carries no policy"
                                                    : "an Alice's result carries her policy"));
        continue;
      }
      ResultRow result;
      result.key = c.result.key;
      result.digest = c.result.digest;
      result.metrics = std::move(c.result.metrics);
      result.curves = std::move(c.result.curves);
      result.created_ms = now;
      if (!c.result.policy.empty()) {
        result.policy_digest = c.result.policy_digest;
        batch.policies.emplace_back(result.policy_digest, std::move(c.result.policy));
      }
      batch.results.push_back(std::move(result));
      JobRow done = job.row;
      done.state = JobState::kDone;
      done.error.clear();
      done.updated_ms = now;
      if (done.lease_id != c.lease_id) done.worker = c.worker_id;  // a late but valid result
      batch.jobs.push_back(std::move(done));
      if (wit != workers_.end()) completed_by[c.worker_id]++;
      in_group.insert(c.job_id);
      accepted.push_back(i);
    }
    if (accepted.empty()) return out;
    for (const auto& [id, n] : completed_by) {
      WorkerRow w = workers_.at(id).row;
      w.completed += n;
      batch.workers.push_back(w);
    }
    if (auto st = ApplyLocked(batch); !st.ok()) {
      for (size_t i : accepted) out[i] = st;
      return out;
    }
    for (const auto& [id, n] : completed_by) workers_.at(id).row.completed += n;
    for (size_t k = 0; k < accepted.size(); ++k) {  // ApplyLocked leaves the batch's own rows as they were
      SetJobLocked(jobs_.at(batch.jobs[k].id), std::move(batch.jobs[k]));
      out[accepted[k]] = true;
    }

    // Unblock the Bobs of these Alices (a second, separate batch: the results are safe
    // already, and on a restart blocked Bobs of done Alices are resolved again by the same
    // code). A Bob that cannot be resolved fails its Alice's call, which the worker retries.
    Batch unblock;
    std::vector<size_t> unblocking;  // indexes into group whose Alice has Bobs in `unblock`
    for (size_t i : accepted) {
      auto bobs = bobs_of_.find(group[i].job_id);
      if (bobs == bobs_of_.end()) continue;
      std::vector<JobRow> rows;
      absl::Status st;
      for (int64_t b : bobs->second) {
        Job& bob = jobs_.at(b);
        if (bob.row.state != JobState::kBlocked) continue;
        auto r = ResolveBobLocked(bob, now);
        if (!r.ok()) {
          st = r.status();
          break;
        }
        rows.push_back(*std::move(r));
      }
      if (!st.ok()) {
        out[i] = st;
        continue;
      }
      if (rows.empty()) continue;
      for (auto& r : rows) unblock.jobs.push_back(std::move(r));
      unblocking.push_back(i);
    }
    if (auto st = ApplyLocked(unblock); !st.ok()) {
      for (size_t i : unblocking) out[i] = st;
    } else {
      for (const auto& r : unblock.jobs) SetJobLocked(jobs_.at(r.id), r);
      unblocked_any = !unblock.jobs.empty();
    }
    // Nothing left to run: the database may as well be made whole now, while clients read
    // their results, rather than when the coordinator closes it.
    if (leased_.empty() && NothingPendingLocked()) {
      store_->CheckpointSoon(true);
    }
  }
  if (unblocked_any) Notify();
  return out;
}

absl::StatusOr<bool> Scheduler::Fail(const std::string& worker_id, int64_t job_id, int64_t lease_id,
                                     const std::string& error, bool hand_back) {
  bool requeued = false;
  {
    std::lock_guard lock(mu_);
    auto it = jobs_.find(job_id);
    if (it == jobs_.end()) return NotFound("job", job_id);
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
    if (r.state == JobState::kFailed) {
      auto bobs = bobs_of_.find(job_id);
      if (bobs != bobs_of_.end()) {
        for (int64_t b : bobs->second) {
          JobRow br = jobs_.at(b).row;
          if (IsTerminal(br.state)) continue;
          br.state = JobState::kFailed;
          br.error = Cat("alice job ", job_id, " failed");
          br.updated_ms = now;
          batch.jobs.push_back(std::move(br));
        }
      }
    }
    if (auto st = ApplyLocked(batch); !st.ok()) return st;
    for (const auto& row : batch.jobs) SetJobLocked(jobs_.at(row.id), row);
    requeued = r.state == JobState::kPending;
  }
  if (requeued) Notify();
  return true;
}

absl::Status Scheduler::Tick() {
  bool requeued = false;
  {
    std::lock_guard lock(mu_);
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
    for (const auto& r : batch.jobs) SetJobLocked(jobs_.at(r.id), r);
    requeued = !batch.jobs.empty();
  }
  if (requeued) Notify();
  return absl::OkStatus();
}

absl::Status Scheduler::Flush() {
  std::lock_guard lock(mu_);
  if (dirty_.empty()) return absl::OkStatus();
  Batch batch;  // ApplyLocked adds the unwritten leases
  return ApplyLocked(batch);
}

}  // namespace tells
