// MemoryStore: the in-memory fake of Store for scheduler unit tests. Same contract as
// SqliteStore (tests/unit/store_test.cc runs on both), including insert-once results.
#include <algorithm>
#include <mutex>

#include "server/store.h"

namespace tells {
namespace {

class MemoryStore final : public Store {
 public:
  absl::Status Apply(const Batch& b) override {
    std::lock_guard lock(mu_);
    for (const auto& j : b.jobs) {
      if (!sweeps_.contains(j.sweep_id) &&
          std::none_of(b.sweeps.begin(), b.sweeps.end(),
                       [&](const SweepRow& s) { return s.id == j.sweep_id; })) {
        return absl::InternalError("memory store: job refers to a missing sweep (foreign key)");
      }
    }
    for (const auto& s : b.sweeps) {
      auto it = sweeps_.find(s.id);
      if (it == sweeps_.end()) {
        sweeps_[s.id] = s;
      } else {
        it->second.priority = s.priority;
        it->second.cancelled = s.cancelled;
      }
    }
    for (const auto& [digest, json] : b.policies) policies_.emplace(digest, json);
    for (const auto& r : b.results) results_.emplace(r.key, r);
    for (const auto& j : b.jobs) {
      auto it = jobs_.find(j.id);
      if (it == jobs_.end()) {
        jobs_[j.id] = j;
      } else {
        const std::string config = it->second.config_json;
        it->second = j;
        it->second.config_json = config;  // immutable after insert, as in SQLite
      }
    }
    for (const auto& w : b.workers) {
      auto it = workers_.find(w.id);
      if (it == workers_.end()) {
        workers_[w.id] = w;
      } else {
        const int64_t registered = it->second.registered_ms;
        it->second = w;
        it->second.registered_ms = registered;
      }
    }
    return absl::OkStatus();
  }

  absl::StatusOr<Snapshot> Load() override {
    std::lock_guard lock(mu_);
    Snapshot s;
    for (const auto& [id, r] : sweeps_) s.sweeps.push_back(r);
    for (const auto& [id, r] : jobs_) {
      s.jobs.push_back(r);
      s.jobs.back().config_json.clear();  // as SqliteStore: read with GetJobConfig
    }
    for (const auto& [id, r] : workers_)
      s.max_worker_number = std::max(s.max_worker_number, WorkerNumber(id));
    s.workers = WorkersLocked();
    std::erase_if(s.workers, [](const WorkerRow& w) { return w.forgotten_ms != 0; });
    return s;
  }

  absl::StatusOr<WorkerRows> GetWorkers(size_t forgotten_limit) override {
    std::lock_guard lock(mu_);
    WorkerRows out;
    out.rows = WorkersLocked();
    const auto forgotten = static_cast<size_t>(std::count_if(
        out.rows.begin(), out.rows.end(), [](const WorkerRow& w) { return w.forgotten_ms != 0; }));
    int64_t skip = static_cast<int64_t>(forgotten > forgotten_limit ? forgotten - forgotten_limit : 0);
    out.forgotten_left_out = skip;
    std::erase_if(out.rows, [&skip](const WorkerRow& w) { return w.forgotten_ms != 0 && skip-- > 0; });
    return out;
  }

  absl::StatusOr<std::optional<ResultRow>> GetResult(const std::string& key) override {
    std::lock_guard lock(mu_);
    auto it = results_.find(key);
    if (it == results_.end()) return std::optional<ResultRow>();
    return std::optional<ResultRow>(it->second);
  }

  absl::StatusOr<bool> HasResult(const std::string& key) override {
    std::lock_guard lock(mu_);
    return results_.contains(key);
  }

  absl::StatusOr<std::string> GetJobConfig(int64_t job_id) override {
    std::lock_guard lock(mu_);
    auto it = jobs_.find(job_id);
    if (it == jobs_.end()) return absl::NotFoundError("no such job");
    return it->second.config_json;
  }

  absl::StatusOr<std::map<int64_t, std::string>> GetSweepJobConfigs(int64_t sweep_id, int64_t first_id,
                                                                    int64_t last_id) override {
    std::lock_guard lock(mu_);
    std::map<int64_t, std::string> out;
    for (const auto& [id, j] : jobs_) {
      if (j.sweep_id == sweep_id && id >= first_id && id <= last_id) out[id] = j.config_json;
    }
    return out;
  }

  absl::StatusOr<std::map<std::string, std::map<std::string, double>>> GetSweepMetrics(
      int64_t sweep_id, int64_t first_id, int64_t last_id) override {
    std::lock_guard lock(mu_);
    std::map<std::string, std::map<std::string, double>> out;
    for (const auto& [id, j] : jobs_) {
      if (j.sweep_id != sweep_id || id < first_id || id > last_id) continue;
      auto it = results_.find(j.key);
      if (it != results_.end()) out[j.key] = it->second.metrics;
    }
    return out;
  }

  absl::StatusOr<std::optional<std::string>> GetPolicy(const std::string& digest) override {
    std::lock_guard lock(mu_);
    auto it = policies_.find(digest);
    if (it == policies_.end()) return std::optional<std::string>();
    return std::optional<std::string>(it->second);
  }

  absl::StatusOr<std::pair<int64_t, int64_t>> MaxIds() override {
    std::lock_guard lock(mu_);
    return std::make_pair(sweeps_.empty() ? 0 : sweeps_.rbegin()->first,
                          jobs_.empty() ? 0 : jobs_.rbegin()->first);
  }

  absl::Status Backup(const std::string& /*path*/) override {
    return absl::UnimplementedError("the memory store has no file to back up");
  }

 private:
  std::mutex mu_;
  std::map<int64_t, SweepRow> sweeps_;
  std::map<int64_t, JobRow> jobs_;
  std::map<std::string, ResultRow> results_;
  std::map<std::string, std::string> policies_;
  std::map<std::string, WorkerRow> workers_;

  std::vector<WorkerRow> WorkersLocked() const {
    std::vector<WorkerRow> out;
    for (const auto& [id, r] : workers_) out.push_back(r);
    std::stable_sort(out.begin(), out.end(), [](const WorkerRow& a, const WorkerRow& b) {
      return a.registered_ms < b.registered_ms;
    });
    return out;
  }
};

}  // namespace

std::unique_ptr<Store> NewMemoryStore() { return std::make_unique<MemoryStore>(); }

}  // namespace tells
