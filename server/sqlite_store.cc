#include "server/sqlite_store.h"

#include <algorithm>
#include <filesystem>

#include "common/base/status.h"
#include "common/base/strings.h"
#include "server/sqlite_schema.h"

namespace tells {
namespace {

void Bind(sqlite3_stmt* s, int i, int64_t v) { sqlite3_bind_int64(s, i, v); }
void Bind(sqlite3_stmt* s, int i, int32_t v) { sqlite3_bind_int(s, i, v); }
void Bind(sqlite3_stmt* s, int i, bool v) { sqlite3_bind_int(s, i, v ? 1 : 0); }
void Bind(sqlite3_stmt* s, int i, double v) { sqlite3_bind_double(s, i, v); }
void Bind(sqlite3_stmt* s, int i, const std::string& v) { BindText(s, i, v); }
// Bytes that are not text (serialized messages).
struct Blob {
  const std::string& bytes;
};
void Bind(sqlite3_stmt* s, int i, Blob v) { BindBlob(s, i, v.bytes); }

constexpr const char* kWrites[] = {
    "INSERT INTO sweeps(id, name, source, yaml, priority, cancelled, created_ms, owner, request_id) VALUES "
    "(?, ?, ?, ?, ?, ?, ?, ?, ?) "
    "ON CONFLICT(id) DO UPDATE SET priority = excluded.priority, cancelled = excluded.cancelled",
    "INSERT INTO jobs(id, sweep_id, role, alice_job, config_json, key, state, attempts, lease_id, worker, "
    "lease_expiry_ms, reused, error, updated_ms, verified) VALUES (?, ?, ?, NULLIF(?, 0), ?, ?, ?, ?, ?, ?, "
    "?, "
    "?, ?, ?, ?) "
    "ON CONFLICT(id) DO UPDATE SET state = excluded.state, attempts = excluded.attempts, "
    "lease_id = excluded.lease_id, worker = excluded.worker, lease_expiry_ms = excluded.lease_expiry_ms, "
    "reused = excluded.reused, error = excluded.error, updated_ms = excluded.updated_ms, "
    "verified = excluded.verified",
    // A job's key changes rarely (a Bob's, once his Alice's policy is known): set only then.
    // A key in the upsert's SET would rewrite its jobs_by_key entry, a random leaf of that
    // index, with every lease and completion, even when the key is the same.
    "UPDATE jobs SET key = ?2 WHERE id = ?1 AND key <> ?2",
    "INSERT INTO results(key, digest, curves, policy_digest, created_ms) VALUES (?, ?, ?, NULLIF(?, ''), ?) "
    "ON CONFLICT(key) DO NOTHING",
    "INSERT INTO metrics(result, name, value) VALUES (?, ?, ?) ON CONFLICT(result, name) DO NOTHING",
    "INSERT INTO policies(digest, policy) VALUES (?, ?) ON CONFLICT(digest) DO NOTHING",
    "INSERT INTO workers(id, name, slots, registered_ms, last_seen_ms, completed, forgotten_ms, "
    "secret_sha256) "
    "VALUES (?, ?, ?, ?, ?, ?, ?, ?) ON CONFLICT(id) DO UPDATE SET name = excluded.name, slots = "
    "excluded.slots, last_seen_ms = excluded.last_seen_ms, completed = excluded.completed, forgotten_ms = "
    "excluded.forgotten_ms, secret_sha256 = excluded.secret_sha256",
};

}  // namespace

SqliteStore::~SqliteStore() {
  checkpointer_.reset();
  absl::MutexLock lock(&mu_);
  stmts_.clear();
  cache_.clear();
  if (db_ != nullptr) sqlite3_close_v2(db_);  // the last connection: checkpoints and removes the WAL
}

namespace {

// SQLite's own check of every page and index (without matching indexes to their tables),
// before the coordinator trusts the file. A damaged file is not opened: carrying on would
// fail some writes and not others.
absl::Status QuickCheck(sqlite3* db, const std::string& path) {
  Stmt q(db, "PRAGMA quick_check(5)");
  std::vector<std::string> problems;
  int rc = SQLITE_ROW;
  while (q.ok() && (rc = sqlite3_step(q.get())) == SQLITE_ROW) problems.push_back(ColumnText(q.get(), 0));
  if (q.ok() && rc == SQLITE_DONE && problems == std::vector<std::string>{"ok"}) return absl::OkStatus();
  std::string found = problems.empty() ? std::string(sqlite3_errmsg(db)) : problems.front();
  std::replace(found.begin(), found.end(), '\n', ' ');
  return absl::DataLossError(Cat(path, ": the database is damaged (", found,
                                 "); the coordinator does not start on it. Restore the last backup made with "
                                 "`tells export` (copy it over this file and remove ",
                                 path, "-wal), or save what can be read with `sqlite3 ", path, " .recover`"));
}

// An error of opening `path`, saying which file (a read-only one, a damaged one).
absl::Status Named(const std::string& path, const absl::Status& st) {
  if (st.ok() || st.message().rfind(path, 0) == 0) return st;
  return absl::Status(st.code(), Cat(path, ": ", st.message()));
}

}  // namespace

absl::Status SqliteStore::Open(const std::string& path, const SqliteOptions& options) {
  absl::MutexLock lock(&mu_);
  return Named(path, OpenLocked(path, options));
}

absl::Status SqliteStore::OpenLocked(const std::string& path, const SqliteOptions& options) {
  // A database made now holds nothing until its schema is in: it is made without waiting
  // for the disk. A crash meanwhile loses nothing: at worst the file is made again.
  std::error_code ec;
  const bool fresh = !std::filesystem::exists(path, ec) || std::filesystem::file_size(path, ec) == 0;
  if (sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX,
                      nullptr) != SQLITE_OK) {
    return absl::UnavailableError(
        Cat(path, ": cannot open database: ", db_ ? sqlite3_errmsg(db_) : "out of memory"));
  }
  sqlite3_busy_timeout(db_, 5000);
  for (const char* pragma : {fresh ? "PRAGMA synchronous=OFF" : "PRAGMA synchronous=NORMAL",
                             "PRAGMA journal_mode=WAL", "PRAGMA foreign_keys=ON"}) {
    RETURN_IF_ERROR(SqliteExec(db_, pragma));
  }
  if (options.cache_mb > 0) {
    RETURN_IF_ERROR(SqliteExec(db_, Cat("PRAGMA cache_size=-", int64_t{1024} * options.cache_mb).c_str()));
  }
  if (!fresh) RETURN_IF_ERROR(QuickCheck(db_, path));
  RETURN_IF_ERROR(MigrateSchema(db_, path));
  // From here on a commit survives the process (WAL), and a checkpoint waits for the disk,
  // so that it survives the machine too.
  RETURN_IF_ERROR(SqliteExec(db_, "PRAGMA synchronous=NORMAL"));
  RETURN_IF_ERROR(Prepare());
  if (!options.checkpoints) {
    sqlite3_wal_autocheckpoint(db_, 0);
    return absl::OkStatus();
  }
  mu_.Unlock();  // the checkpointer takes it to turn the writer's own checkpoints off
  checkpointer_ = Checkpointer::Start(path, db_, &mu_);
  mu_.Lock();
  return absl::OkStatus();
}

absl::Status SqliteStore::Prepare() {
  for (const char* s : kWrites) {
    stmts_.push_back(std::make_unique<Stmt>(db_, s));
    if (!stmts_.back()->ok()) return absl::InternalError(Cat("sqlite: prepare: ", sqlite3_errmsg(db_)));
  }
  return absl::OkStatus();
}

template <class... Args>
absl::Status SqliteStore::Run(StmtId id, const Args&... args) {
  sqlite3_stmt* s = stmts_[id]->get();
  sqlite3_reset(s);
  int i = 0;
  (Bind(s, ++i, args), ...);
  const int rc = sqlite3_step(s);
  sqlite3_reset(s);
  absl::Status st = rc == SQLITE_DONE ? absl::OkStatus() : SqliteError(db_, "write");  // before anything else
  sqlite3_clear_bindings(s);
  return st;
}

absl::Status SqliteStore::Apply(const Batch& b) {
  {
    absl::MutexLock lock(&mu_);
    if (b.empty()) return absl::OkStatus();
    RETURN_IF_ERROR(SqliteExec(db_, "BEGIN IMMEDIATE"));
    absl::Status st = ApplyLocked(b);
    if (st.ok()) st = SqliteExec(db_, "COMMIT");
    if (!st.ok()) {
      SqliteExec(db_, "ROLLBACK").IgnoreError();
      return st;
    }
  }
  if (checkpointer_) checkpointer_->Committed();
  return absl::OkStatus();
}

absl::Status SqliteStore::ApplyLocked(const Batch& b) {
  for (const auto& r : b.sweeps) {
    RETURN_IF_ERROR(Run(kUpsertSweep, r.id, r.name, r.source, r.yaml, r.priority, r.cancelled, r.created_ms,
                        r.owner, r.request_id));
  }
  for (const auto& [digest, policy] : b.policies) RETURN_IF_ERROR(Run(kInsertPolicy, digest, Blob{policy}));
  for (const auto& r : b.results) {
    RETURN_IF_ERROR(Run(kInsertResult, r.key, r.digest, Blob{r.curves}, r.policy_digest, r.created_ms));
    if (sqlite3_changes(db_) == 0) continue;  // recorded before: the first result's metrics stay
    const int64_t id = sqlite3_last_insert_rowid(db_);
    for (const auto& [name, value] : r.metrics) RETURN_IF_ERROR(Run(kInsertMetric, id, name, value));
  }
  for (const auto& r : b.jobs) {
    const int64_t last_insert = sqlite3_last_insert_rowid(db_);
    RETURN_IF_ERROR(Run(kUpsertJob, r.id, r.sweep_id, std::string(RoleName(r.role)), r.alice_job,
                        r.config_json, r.key, static_cast<int32_t>(r.state), r.attempts, r.lease_id, r.worker,
                        r.lease_expiry_ms, r.reused, r.error, r.updated_ms, r.verified));
    // A row just inserted has its key; an upsert that updated leaves the last inserted
    // rowid as it was (so when it was this job's already, the key is set to be sure).
    const bool inserted = last_insert != r.id && sqlite3_last_insert_rowid(db_) == r.id;
    if (!inserted) RETURN_IF_ERROR(Run(kUpdateJobKey, r.id, r.key));
  }
  for (const auto& r : b.workers) {
    RETURN_IF_ERROR(Run(kUpsertWorker, r.id, r.name, r.slots, r.registered_ms, r.last_seen_ms, r.completed,
                        r.forgotten_ms, r.secret_sha256, r.quarantined_ms, r.quarantine_reason));
  }
  return absl::OkStatus();
}

void SqliteStore::CheckpointSoon(bool idle) {
  if (checkpointer_) checkpointer_->Soon(idle);
}

int64_t SqliteStore::CacheSpills() {
  absl::MutexLock lock(&mu_);
  int current = 0, highwater = 0;
  sqlite3_db_status(db_, SQLITE_DBSTATUS_CACHE_SPILL, &current, &highwater, 0);
  return current;
}

absl::Status SqliteStore::Backup(const std::string& path) {
  absl::MutexLock lock(&mu_);
  sqlite3* dest = nullptr;
  if (sqlite3_open(path.c_str(), &dest) != SQLITE_OK) {
    const std::string msg = dest ? sqlite3_errmsg(dest) : "out of memory";
    sqlite3_close(dest);
    return absl::UnavailableError(Cat(path, ": ", msg));
  }
  sqlite3_backup* b = sqlite3_backup_init(dest, "main", db_, "main");
  int rc = SQLITE_ERROR;
  if (b != nullptr) {
    rc = sqlite3_backup_step(b, -1);
    sqlite3_backup_finish(b);
  }
  const std::string msg = sqlite3_errmsg(dest);
  sqlite3_close(dest);
  if (rc != SQLITE_DONE) return absl::InternalError(Cat("backup to ", path, " failed: ", msg));
  return absl::OkStatus();
}

const char* JobStateName(JobState s) {
  switch (s) {
    case JobState::kBlocked:
      return "blocked";
    case JobState::kPending:
      return "pending";
    case JobState::kLeased:
      return "leased";
    case JobState::kDone:
      return "done";
    case JobState::kFailed:
      return "failed";
    case JobState::kCancelled:
      return "cancelled";
  }
  return "?";
}

absl::StatusOr<std::unique_ptr<Store>> OpenSqliteStore(const std::string& path,
                                                       const SqliteOptions& options) {
  auto store = std::make_unique<SqliteStore>();
  RETURN_IF_ERROR(store->Open(path, options));
  return std::unique_ptr<Store>(std::move(store));
}

}  // namespace tells
