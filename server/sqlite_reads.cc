// SqliteStore's reads (sqlite_store.h).
#include "common/base/status.h"
#include "common/base/strings.h"
#include "server/sqlite_store.h"

namespace tells {

class SqliteStore::ReadTransaction {
 public:
  explicit ReadTransaction(SqliteStore* s) ABSL_EXCLUSIVE_LOCKS_REQUIRED(s->mu_)
      : db_(sqlite3_get_autocommit(s->db_) != 0 && SqliteExec(s->db_, "BEGIN").ok() ? s->db_ : nullptr) {}
  ~ReadTransaction() {
    if (db_ != nullptr) SqliteExec(db_, "COMMIT").IgnoreError();  // a read commits nothing
  }
  ReadTransaction(const ReadTransaction&) = delete;
  ReadTransaction& operator=(const ReadTransaction&) = delete;

 private:
  sqlite3* db_;
};

StmtUse SqliteStore::Cached(const char* sql) {
  auto& stmt = cache_[sql];
  if (!stmt) stmt = std::make_unique<Stmt>(db_, sql);
  return StmtUse(stmt->get());
}

absl::StatusOr<Snapshot> SqliteStore::Load() {
  absl::MutexLock lock(&mu_);
  Snapshot snap;
  {
    Stmt q(db_,
           "SELECT id, name, source, yaml, priority, cancelled, created_ms, owner, request_id FROM sweeps "
           "ORDER BY id");
    while (sqlite3_step(q.get()) == SQLITE_ROW) {
      SweepRow r;
      r.id = sqlite3_column_int64(q.get(), 0);
      r.name = ColumnText(q.get(), 1);
      r.source = ColumnText(q.get(), 2);
      r.yaml = ColumnText(q.get(), 3);
      r.priority = sqlite3_column_int(q.get(), 4);
      r.cancelled = sqlite3_column_int(q.get(), 5) != 0;
      r.created_ms = sqlite3_column_int64(q.get(), 6);
      r.owner = ColumnText(q.get(), 7);
      r.request_id = ColumnText(q.get(), 8);
      snap.sweeps.push_back(std::move(r));
    }
  }
  {
    Stmt q(db_,
           "SELECT id, sweep_id, role, IFNULL(alice_job, 0), key, state, attempts, lease_id, worker, "
           "lease_expiry_ms, reused, error, updated_ms, verified FROM jobs ORDER BY id");
    while (sqlite3_step(q.get()) == SQLITE_ROW) {
      JobRow r;
      r.id = sqlite3_column_int64(q.get(), 0);
      r.sweep_id = sqlite3_column_int64(q.get(), 1);
      r.role = ParseRole(ColumnText(q.get(), 2)).value_or(Role::kAlice);  // the schema allows no other
      r.alice_job = sqlite3_column_int64(q.get(), 3);
      r.key = ColumnText(q.get(), 4);
      r.state = static_cast<JobState>(sqlite3_column_int(q.get(), 5));
      r.attempts = sqlite3_column_int(q.get(), 6);
      r.lease_id = sqlite3_column_int64(q.get(), 7);
      r.worker = ColumnText(q.get(), 8);
      r.lease_expiry_ms = sqlite3_column_int64(q.get(), 9);
      r.reused = sqlite3_column_int(q.get(), 10) != 0;
      r.error = ColumnText(q.get(), 11);
      r.verified = sqlite3_column_int(q.get(), 13) != 0;
      r.updated_ms = sqlite3_column_int64(q.get(), 12);
      snap.jobs.push_back(std::move(r));
    }
  }
  ASSIGN_OR_RETURN(snap.workers, WorkersLocked(kEveryForgotten, &snap.max_worker_number));
  return snap;
}

absl::StatusOr<std::optional<ResultRow>> SqliteStore::GetResult(const std::string& key) {
  absl::MutexLock lock(&mu_);
  auto q =
      Cached("SELECT digest, curves, IFNULL(policy_digest, ''), created_ms, id FROM results WHERE key = ?");
  BindText(q.get(), 1, key);
  const int rc = sqlite3_step(q.get());
  if (rc == SQLITE_DONE) return std::optional<ResultRow>();
  if (rc != SQLITE_ROW) return SqliteError(db_, "reading a result");
  ResultRow r;
  r.key = key;
  r.digest = ColumnText(q.get(), 0);
  r.curves = ColumnText(q.get(), 1);
  r.policy_digest = ColumnText(q.get(), 2);
  r.created_ms = sqlite3_column_int64(q.get(), 3);
  auto m = Cached("SELECT name, value FROM metrics WHERE result = ? ORDER BY name");
  sqlite3_bind_int64(m.get(), 1, sqlite3_column_int64(q.get(), 4));
  while (sqlite3_step(m.get()) == SQLITE_ROW)
    r.metrics[ColumnText(m.get(), 0)] = sqlite3_column_double(m.get(), 1);
  return std::optional<ResultRow>(std::move(r));
}

absl::StatusOr<bool> SqliteStore::HasResultLocked(const std::string& key) {
  auto q = Cached("SELECT 1 FROM results WHERE key = ?");
  BindText(q.get(), 1, key);
  const int rc = sqlite3_step(q.get());
  if (rc != SQLITE_ROW && rc != SQLITE_DONE) return SqliteError(db_, "reading a result");
  return rc == SQLITE_ROW;
}

absl::StatusOr<bool> SqliteStore::HasResult(const std::string& key) {
  absl::MutexLock lock(&mu_);
  return HasResultLocked(key);
}

// The many-key reads run in one read transaction: each statement on its own would take
// and drop the database's shared lock every time.
absl::StatusOr<std::vector<bool>> SqliteStore::HasResults(const std::vector<std::string>& keys) {
  absl::MutexLock lock(&mu_);
  ReadTransaction txn(this);
  return ReadEach<bool>(
      keys, [&](const std::string& k) ABSL_NO_THREAD_SAFETY_ANALYSIS { return HasResultLocked(k); });
}

absl::StatusOr<std::string> SqliteStore::GetJobConfigLocked(int64_t job_id) {
  auto q = Cached("SELECT config_json FROM jobs WHERE id = ?");
  sqlite3_bind_int64(q.get(), 1, job_id);
  const int rc = sqlite3_step(q.get());
  if (rc == SQLITE_DONE) return absl::NotFoundError(Cat("no job ", job_id));
  if (rc != SQLITE_ROW) return SqliteError(db_, "reading a job");
  return ColumnText(q.get(), 0);
}

absl::StatusOr<std::string> SqliteStore::GetJobConfig(int64_t job_id) {
  absl::MutexLock lock(&mu_);
  return GetJobConfigLocked(job_id);
}

absl::StatusOr<std::vector<std::string>> SqliteStore::GetJobConfigs(const std::vector<int64_t>& job_ids) {
  absl::MutexLock lock(&mu_);
  ReadTransaction txn(this);
  return ReadEach<std::string>(
      job_ids, [&](int64_t id) ABSL_NO_THREAD_SAFETY_ANALYSIS { return GetJobConfigLocked(id); });
}

absl::StatusOr<std::map<int64_t, std::string>> SqliteStore::GetSweepJobConfigs(int64_t sweep_id,
                                                                               int64_t first_id,
                                                                               int64_t last_id) {
  absl::MutexLock lock(&mu_);
  Stmt q(db_, "SELECT id, config_json FROM jobs WHERE sweep_id = ? AND id BETWEEN ? AND ?");
  sqlite3_bind_int64(q.get(), 1, sweep_id);
  sqlite3_bind_int64(q.get(), 2, first_id);
  sqlite3_bind_int64(q.get(), 3, last_id);
  std::map<int64_t, std::string> out;
  int rc = 0;
  while ((rc = sqlite3_step(q.get())) == SQLITE_ROW)
    out[sqlite3_column_int64(q.get(), 0)] = ColumnText(q.get(), 1);
  if (rc != SQLITE_DONE) return SqliteError(db_, "reading jobs");
  return out;
}

absl::StatusOr<std::map<std::string, std::map<std::string, double>>> SqliteStore::GetSweepMetrics(
    int64_t sweep_id, int64_t first_id, int64_t last_id) {
  absl::MutexLock lock(&mu_);
  Stmt q(db_,
         "SELECT r.key, m.name, m.value FROM results r JOIN metrics m ON m.result = r.id WHERE r.key IN "
         "(SELECT key FROM jobs WHERE sweep_id = ? AND id BETWEEN ? AND ?)");
  sqlite3_bind_int64(q.get(), 1, sweep_id);
  sqlite3_bind_int64(q.get(), 2, first_id);
  sqlite3_bind_int64(q.get(), 3, last_id);
  std::map<std::string, std::map<std::string, double>> out;
  std::map<std::string, double>* last = nullptr;  // rows come grouped by key
  std::string_view last_key;
  int rc = 0;
  while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
    const std::string_view key(reinterpret_cast<const char*>(sqlite3_column_text(q.get(), 0)),
                               static_cast<size_t>(sqlite3_column_bytes(q.get(), 0)));
    if (last == nullptr || key != last_key) {
      auto it = out.try_emplace(std::string(key)).first;
      last = &it->second;
      last_key = it->first;
    }
    last->emplace(ColumnText(q.get(), 1), sqlite3_column_double(q.get(), 2));
  }
  if (rc != SQLITE_DONE) return SqliteError(db_, "reading metrics");
  return out;
}

absl::StatusOr<std::optional<std::string>> SqliteStore::GetPolicy(const std::string& digest) {
  absl::MutexLock lock(&mu_);
  auto q = Cached("SELECT policy FROM policies WHERE digest = ?");
  BindText(q.get(), 1, digest);
  const int rc = sqlite3_step(q.get());
  if (rc == SQLITE_DONE) return std::optional<std::string>();
  if (rc != SQLITE_ROW) return SqliteError(db_, "reading a policy");
  return std::optional<std::string>(ColumnText(q.get(), 0));
}

absl::StatusOr<WorkerRows> SqliteStore::GetWorkers(size_t forgotten_limit) {
  absl::MutexLock lock(&mu_);
  auto n = Cached("SELECT COUNT(*) FROM workers WHERE forgotten_ms != 0");
  if (sqlite3_step(n.get()) != SQLITE_ROW) return SqliteError(db_, "counting workers");
  const auto forgotten = static_cast<size_t>(sqlite3_column_int64(n.get(), 0));
  WorkerRows out;
  out.forgotten_left_out =
      static_cast<int64_t>(forgotten > forgotten_limit ? forgotten - forgotten_limit : 0);
  ASSIGN_OR_RETURN(out.rows, WorkersLocked(out.forgotten_left_out));
  return out;
}

absl::StatusOr<std::vector<WorkerRow>> SqliteStore::WorkersLocked(int64_t skip_forgotten,
                                                                  int64_t* max_number) {
  std::vector<WorkerRow> out;
  auto q = Cached(
      "SELECT id, name, slots, registered_ms, last_seen_ms, completed, forgotten_ms, secret_sha256 FROM "
      "workers "
      "ORDER BY registered_ms, id");
  int rc = SQLITE_ROW;
  while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
    if (max_number != nullptr) *max_number = std::max(*max_number, WorkerNumber(ColumnText(q.get(), 0)));
    if (skip_forgotten > 0 && sqlite3_column_int64(q.get(), 6) != 0) {
      --skip_forgotten;  // stepped over, never kept
      continue;
    }
    WorkerRow r;
    r.id = ColumnText(q.get(), 0);
    r.name = ColumnText(q.get(), 1);
    r.slots = sqlite3_column_int(q.get(), 2);
    r.registered_ms = sqlite3_column_int64(q.get(), 3);
    r.last_seen_ms = sqlite3_column_int64(q.get(), 4);
    r.completed = sqlite3_column_int64(q.get(), 5);
    r.forgotten_ms = sqlite3_column_int64(q.get(), 6);
    r.secret_sha256 = ColumnText(q.get(), 7);
    r.quarantined_ms = sqlite3_column_int64(q.get(), 8);
    r.quarantine_reason = ColumnText(q.get(), 9);
    out.push_back(std::move(r));
  }
  if (rc != SQLITE_DONE) return SqliteError(db_, "reading workers");
  return out;
}

absl::StatusOr<std::pair<int64_t, int64_t>> SqliteStore::MaxIds() {
  absl::MutexLock lock(&mu_);
  Stmt q(db_, "SELECT (SELECT IFNULL(MAX(id), 0) FROM sweeps), (SELECT IFNULL(MAX(id), 0) FROM jobs)");
  if (sqlite3_step(q.get()) != SQLITE_ROW) return SqliteError(db_, "reading ids");
  return std::make_pair(sqlite3_column_int64(q.get(), 0), sqlite3_column_int64(q.get(), 1));
}

}  // namespace tells
