// SqliteStore: the coordinator's database (store.h's contract). WAL mode, one writing
// connection (the coordinator is the only writer), foreign keys on, the schema and its
// migrations in sqlite_schema.h, prepared statements reused, one transaction per Batch,
// checkpoints on a connection of their own (sqlite_checkpointer.h).
//
// Its methods are split between sqlite_store.cc (opening, writing) and sqlite_reads.cc.
// Thread-safety: every use of the writing connection holds mu_.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "server/sqlite_checkpointer.h"
#include "server/sqlite_util.h"
#include "server/store.h"

namespace tells {

class SqliteStore final : public Store {
 public:
  SqliteStore() = default;
  ~SqliteStore() override;
  absl::Status Open(const std::string& path, const SqliteOptions& options);

  absl::Status Apply(const Batch& batch) override;
  absl::StatusOr<Snapshot> Load() override;
  absl::StatusOr<std::optional<ResultRow>> GetResult(const std::string& key) override;
  absl::StatusOr<bool> HasResult(const std::string& key) override;
  absl::StatusOr<std::vector<bool>> HasResults(const std::vector<std::string>& keys) override;
  absl::StatusOr<std::string> GetJobConfig(int64_t job_id) override;
  absl::StatusOr<std::vector<std::string>> GetJobConfigs(const std::vector<int64_t>& job_ids) override;
  absl::StatusOr<std::map<int64_t, std::string>> GetSweepJobConfigs(int64_t sweep_id, int64_t first_id,
                                                                    int64_t last_id) override;
  absl::StatusOr<std::map<std::string, std::map<std::string, double>>> GetSweepMetrics(
      int64_t sweep_id, int64_t first_id, int64_t last_id) override;
  absl::StatusOr<std::optional<std::string>> GetPolicy(const std::string& digest) override;
  absl::StatusOr<WorkerRows> GetWorkers(size_t forgotten_limit) override;
  absl::StatusOr<std::pair<int64_t, int64_t>> MaxIds() override;
  absl::Status Backup(const std::string& path) override;
  void CheckpointSoon(bool idle) override;
  int64_t CacheSpills() override;

 private:
  // A read transaction for the life of the object (mu_ held), if none is open: several
  // reads then share one snapshot and one round of locking.
  class ReadTransaction;

  enum StmtId {
    kUpsertSweep,
    kUpsertJob,
    kUpdateJobKey,
    kInsertResult,
    kInsertMetric,
    kInsertPolicy,
    kUpsertWorker
  };

  absl::Status OpenLocked(const std::string& path, const SqliteOptions& options)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status Prepare() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status ApplyLocked(const Batch& b) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Binds arguments 1..n and steps once. Strings are bound in place, not copied: the
  // bindings are cleared before Run returns.
  template <class... Args>
  absl::Status Run(StmtId id, const Args&... args) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The reads on the scheduling path are prepared once.
  StmtUse Cached(const char* sql) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::StatusOr<std::string> GetJobConfigLocked(int64_t job_id) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::StatusOr<bool> HasResultLocked(const std::string& key) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The worker rows in registration order but for the first `skip_forgotten` forgotten
  // ones (kEveryForgotten: the tracked ones only); `max_number`, if given, gets the
  // highest WorkerNumber of every row, those left out included.
  static constexpr int64_t kEveryForgotten = INT64_MAX;
  absl::StatusOr<std::vector<WorkerRow>> WorkersLocked(int64_t skip_forgotten, int64_t* max_number = nullptr)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  absl::Mutex mu_;
  sqlite3* db_ ABSL_PT_GUARDED_BY(mu_) = nullptr;
  std::vector<std::unique_ptr<Stmt>> stmts_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, std::unique_ptr<Stmt>> cache_ ABSL_GUARDED_BY(mu_);
  std::unique_ptr<Checkpointer> checkpointer_;  // set in Open, before any other use
};

}  // namespace tells
