// SqliteStore: the coordinator's database. WAL mode, one writing connection (the
// coordinator is the only writer), foreign keys on, schema version in PRAGMA user_version
// with ordered migrations, prepared statements reused, one transaction per Batch.
// Checkpoints (copying the WAL into the database file, with its fsync) run on a second
// connection and thread, so that no write waits for one.
#include <sqlite3.h>

#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <map>
#include <mutex>
#include <thread>

#include "common/base/process.h"
#include "common/base/strings.h"
#include "server/store.h"

namespace tells {
namespace {

// Migration i takes the schema from version i to i + 1. Never edit one that has shipped;
// append a new one (and bring kSchema below up to date). New databases get kSchema
// instead; the first migration is what version-1 files were made with.
const char* const kMigrations[] = {
    R"sql(
CREATE TABLE sweeps(
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL,
  source TEXT NOT NULL,
  yaml TEXT NOT NULL,
  priority INTEGER NOT NULL,
  cancelled INTEGER NOT NULL CHECK (cancelled IN (0, 1)),
  created_ms INTEGER NOT NULL);
CREATE TABLE policies(
  digest TEXT PRIMARY KEY,
  json TEXT NOT NULL);
CREATE TABLE results(
  key TEXT PRIMARY KEY,
  digest TEXT NOT NULL,
  curves_json TEXT NOT NULL,
  policy_digest TEXT REFERENCES policies(digest),
  created_ms INTEGER NOT NULL);
CREATE TABLE metrics(
  key TEXT NOT NULL REFERENCES results(key),
  name TEXT NOT NULL,
  value REAL NOT NULL,
  PRIMARY KEY (key, name)) WITHOUT ROWID;
CREATE TABLE jobs(
  id INTEGER PRIMARY KEY,
  sweep_id INTEGER NOT NULL REFERENCES sweeps(id),
  role TEXT NOT NULL CHECK (role IN ('alice', 'bob')),
  alice_job INTEGER REFERENCES jobs(id),
  config_json TEXT NOT NULL,
  key TEXT NOT NULL,
  state INTEGER NOT NULL CHECK (state BETWEEN 1 AND 6),
  attempts INTEGER NOT NULL,
  lease_id INTEGER NOT NULL,
  worker TEXT NOT NULL,
  lease_expiry_ms INTEGER NOT NULL,
  reused INTEGER NOT NULL,
  error TEXT NOT NULL,
  updated_ms INTEGER NOT NULL);
CREATE INDEX jobs_by_sweep ON jobs(sweep_id);
CREATE INDEX jobs_by_key ON jobs(key);
CREATE TABLE workers(
  id TEXT PRIMARY KEY,
  name TEXT NOT NULL,
  slots INTEGER NOT NULL,
  registered_ms INTEGER NOT NULL,
  last_seen_ms INTEGER NOT NULL,
  completed INTEGER NOT NULL);
)sql",
    // 2: results get an integer id, and metrics are keyed by it. Keyed by the result's
    // key (a hash), each result's metric rows landed on a random leaf of the metrics
    // table: ~2 more WAL pages a result (sweeps of 1,000 results: ~10,500 -> ~8,300 WAL
    // frames in a simulation of the coordinator's commits); by id they are appended.
    R"sql(
CREATE TABLE results_v2(
  id INTEGER PRIMARY KEY,
  key TEXT NOT NULL UNIQUE,
  digest TEXT NOT NULL,
  curves_json TEXT NOT NULL,
  policy_digest TEXT REFERENCES policies(digest),
  created_ms INTEGER NOT NULL);
INSERT INTO results_v2(key, digest, curves_json, policy_digest, created_ms)
  SELECT key, digest, curves_json, policy_digest, created_ms FROM results ORDER BY created_ms, rowid;
CREATE TABLE metrics_v2(
  result INTEGER NOT NULL REFERENCES results_v2(id),
  name TEXT NOT NULL,
  value REAL NOT NULL,
  PRIMARY KEY (result, name)) WITHOUT ROWID;
INSERT INTO metrics_v2(result, name, value)
  SELECT r.id, m.name, m.value FROM metrics m JOIN results_v2 r ON r.key = m.key ORDER BY r.id, m.name;
DROP TABLE metrics;
DROP TABLE results;
ALTER TABLE results_v2 RENAME TO results;
ALTER TABLE metrics_v2 RENAME TO metrics;
)sql",
    // 3: workers the coordinator no longer tracks (gone or lost for long) are kept, for
    // `tells workers --all`, with the time it forgot them.
    R"sql(
ALTER TABLE workers ADD COLUMN forgotten_ms INTEGER NOT NULL DEFAULT 0;
)sql",
};
constexpr int kSchemaVersion = static_cast<int>(sizeof(kMigrations) / sizeof(kMigrations[0]));

// The schema at kSchemaVersion, which a new database gets in one step instead of every
// migration in turn (migration 2 alone rebuilt two empty tables and renamed them: ~3 of a
// new coordinator's ~6 ms to open its database). It repeats tables of the first migration
// on purpose: a shipped migration stays as it was, this follows the present, and sharing
// text between them would tie the two until the next change to such a table. Change it
// with every new migration: a test checks that it makes the same tables, columns,
// constraints and indexes as the migrations do
// (`SqliteStore.ANewDatabaseHasTheSchemaTheMigrationsMake`).
const char* const kSchema = R"sql(
CREATE TABLE sweeps(
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL,
  source TEXT NOT NULL,
  yaml TEXT NOT NULL,
  priority INTEGER NOT NULL,
  cancelled INTEGER NOT NULL CHECK (cancelled IN (0, 1)),
  created_ms INTEGER NOT NULL);
CREATE TABLE policies(
  digest TEXT PRIMARY KEY,
  json TEXT NOT NULL);
CREATE TABLE jobs(
  id INTEGER PRIMARY KEY,
  sweep_id INTEGER NOT NULL REFERENCES sweeps(id),
  role TEXT NOT NULL CHECK (role IN ('alice', 'bob')),
  alice_job INTEGER REFERENCES jobs(id),
  config_json TEXT NOT NULL,
  key TEXT NOT NULL,
  state INTEGER NOT NULL CHECK (state BETWEEN 1 AND 6),
  attempts INTEGER NOT NULL,
  lease_id INTEGER NOT NULL,
  worker TEXT NOT NULL,
  lease_expiry_ms INTEGER NOT NULL,
  reused INTEGER NOT NULL,
  error TEXT NOT NULL,
  updated_ms INTEGER NOT NULL);
CREATE INDEX jobs_by_sweep ON jobs(sweep_id);
CREATE INDEX jobs_by_key ON jobs(key);
CREATE TABLE workers(
  id TEXT PRIMARY KEY,
  name TEXT NOT NULL,
  slots INTEGER NOT NULL,
  registered_ms INTEGER NOT NULL,
  last_seen_ms INTEGER NOT NULL,
  completed INTEGER NOT NULL,
  forgotten_ms INTEGER NOT NULL DEFAULT 0);
CREATE TABLE results(
  id INTEGER PRIMARY KEY,
  key TEXT NOT NULL UNIQUE,
  digest TEXT NOT NULL,
  curves_json TEXT NOT NULL,
  policy_digest TEXT REFERENCES policies(digest),
  created_ms INTEGER NOT NULL);
CREATE TABLE metrics(
  result INTEGER NOT NULL REFERENCES results(id),
  name TEXT NOT NULL,
  value REAL NOT NULL,
  PRIMARY KEY (result, name)) WITHOUT ROWID;
)sql";

class Stmt {
 public:
  Stmt(sqlite3* db, const char* sql) {
    sqlite3_prepare_v3(db, sql, -1, SQLITE_PREPARE_PERSISTENT, &s_, nullptr);
  }
  ~Stmt() { sqlite3_finalize(s_); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  sqlite3_stmt* get() const { return s_; }
  bool ok() const { return s_ != nullptr; }

 private:
  sqlite3_stmt* s_ = nullptr;
};

// A cached statement in use: reset and unbound when it goes out of scope.
class StmtUse {
 public:
  explicit StmtUse(sqlite3_stmt* s) : s_(s) {}
  ~StmtUse() {
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }
  StmtUse(const StmtUse&) = delete;
  StmtUse& operator=(const StmtUse&) = delete;
  sqlite3_stmt* get() const { return s_; }

 private:
  sqlite3_stmt* s_;
};

class SqliteStore final : public Store {
 public:
  ~SqliteStore() override {
    {
      std::lock_guard lock(checkpoint_mu_);
      stop_ = true;
    }
    checkpoint_cv_.notify_all();
    if (checkpointer_.joinable()) checkpointer_.join();
    if (checkpoint_db_ != nullptr) sqlite3_close_v2(checkpoint_db_);
    stmts_.clear();
    cache_.clear();
    if (db_ != nullptr) sqlite3_close_v2(db_);  // the last connection: checkpoints and removes the WAL
  }

  absl::Status Open(const std::string& path, const SqliteOptions& options) {
    // A database made now holds nothing until its schema is in: it is made without waiting
    // for the disk (the switch to WAL and the schema cost ~10 fsyncs otherwise). A crash
    // meanwhile loses nothing: at worst the file is unreadable and is made again.
    std::error_code ec;
    const bool fresh = !std::filesystem::exists(path, ec) || std::filesystem::file_size(path, ec) == 0;
    if (sqlite3_open_v2(path.c_str(), &db_,
                        SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX,
                        nullptr) != SQLITE_OK) {
      return absl::UnavailableError(
          Cat(path, ": cannot open database: ", db_ ? sqlite3_errmsg(db_) : "out of memory"));
    }
    sqlite3_busy_timeout(db_, 5000);
    for (const char* pragma : {fresh ? "PRAGMA synchronous=OFF" : "PRAGMA synchronous=NORMAL",
                               "PRAGMA journal_mode=WAL", "PRAGMA foreign_keys=ON"}) {
      if (auto st = Exec(pragma); !st.ok()) return st;
    }
    if (options.cache_mb > 0) {
      if (auto st = Exec(Cat("PRAGMA cache_size=-", int64_t{1024} * options.cache_mb).c_str()); !st.ok())
        return st;
    }
    int version = 0;
    {
      Stmt v(db_, "PRAGMA user_version");
      if (sqlite3_step(v.get()) == SQLITE_ROW) version = sqlite3_column_int(v.get(), 0);
    }
    if (version > kSchemaVersion) {
      return absl::FailedPreconditionError(Cat(path, ": database schema version ", version,
                                               " is newer than this coordinator's (", kSchemaVersion, ")"));
    }
    // One transaction takes the schema to version `to`.
    auto migrate = [&](const char* sql, int to) -> absl::Status {
      if (auto st = Exec("BEGIN IMMEDIATE"); !st.ok()) return st;
      auto st = Exec(sql);
      if (st.ok()) st = Exec(Cat("PRAGMA user_version=", to).c_str());
      if (!st.ok()) {
        Exec("ROLLBACK").IgnoreError();
        return absl::InternalError(
            Cat(path, ": migration to schema version ", to, " failed: ", st.message()));
      }
      return Exec("COMMIT");
    };
    // A database without a schema gets the current one in one step; an older one is
    // migrated version by version.
    if (version == 0) {
      if (auto st = migrate(kSchema, kSchemaVersion); !st.ok()) return st;
    } else {
      for (int v = version; v < kSchemaVersion; ++v) {
        if (auto st = migrate(kMigrations[v], v + 1); !st.ok()) return st;
      }
    }
    // From here on a commit survives the process (WAL, as DESIGN.md asks) and a checkpoint
    // waits for the disk, so that it survives the machine too.
    if (auto st = Exec("PRAGMA synchronous=NORMAL"); !st.ok()) return st;
    if (auto st = Prepare(); !st.ok()) return st;
    if (options.checkpoints) {
      StartCheckpointer(path);
    } else {
      sqlite3_wal_autocheckpoint(db_, 0);
    }
    return absl::OkStatus();
  }

  absl::Status Apply(const Batch& b) override {
    std::lock_guard lock(mu_);
    if (b.empty()) return absl::OkStatus();
    if (auto st = Exec("BEGIN IMMEDIATE"); !st.ok()) return st;
    absl::Status st = ApplyLocked(b);
    if (st.ok()) st = Exec("COMMIT");
    if (!st.ok()) {
      Exec("ROLLBACK").IgnoreError();
      return st;
    }
    {
      std::lock_guard c(checkpoint_mu_);
      ++commits_;
    }
    checkpoint_cv_.notify_one();
    return st;
  }

  int64_t CacheSpills() override {
    std::lock_guard lock(mu_);
    int current = 0, highwater = 0;
    sqlite3_db_status(db_, SQLITE_DBSTATUS_CACHE_SPILL, &current, &highwater, 0);
    return current;
  }

  void CheckpointSoon(bool idle) override {
    {
      std::lock_guard c(checkpoint_mu_);
      soon_ = true;
      truncate_ = truncate_ || idle;
    }
    checkpoint_cv_.notify_one();
  }

  absl::StatusOr<Snapshot> Load() override {
    std::lock_guard lock(mu_);
    Snapshot snap;
    {
      Stmt q(db_, "SELECT id, name, source, yaml, priority, cancelled, created_ms FROM sweeps ORDER BY id");
      while (sqlite3_step(q.get()) == SQLITE_ROW) {
        SweepRow r;
        r.id = sqlite3_column_int64(q.get(), 0);
        r.name = Text(q.get(), 1);
        r.source = Text(q.get(), 2);
        r.yaml = Text(q.get(), 3);
        r.priority = sqlite3_column_int(q.get(), 4);
        r.cancelled = sqlite3_column_int(q.get(), 5) != 0;
        r.created_ms = sqlite3_column_int64(q.get(), 6);
        snap.sweeps.push_back(std::move(r));
      }
    }
    {
      Stmt q(db_,
             "SELECT id, sweep_id, role, IFNULL(alice_job, 0), '', key, state, attempts, lease_id, "
             "worker, "
             "lease_expiry_ms, reused, error, updated_ms FROM jobs ORDER BY id");
      while (sqlite3_step(q.get()) == SQLITE_ROW) {
        JobRow r;
        r.id = sqlite3_column_int64(q.get(), 0);
        r.sweep_id = sqlite3_column_int64(q.get(), 1);
        r.role = Text(q.get(), 2);
        r.alice_job = sqlite3_column_int64(q.get(), 3);
        r.config_json = Text(q.get(), 4);
        r.key = Text(q.get(), 5);
        r.state = static_cast<JobState>(sqlite3_column_int(q.get(), 6));
        r.attempts = sqlite3_column_int(q.get(), 7);
        r.lease_id = sqlite3_column_int64(q.get(), 8);
        r.worker = Text(q.get(), 9);
        r.lease_expiry_ms = sqlite3_column_int64(q.get(), 10);
        r.reused = sqlite3_column_int(q.get(), 11) != 0;
        r.error = Text(q.get(), 12);
        r.updated_ms = sqlite3_column_int64(q.get(), 13);
        snap.jobs.push_back(std::move(r));
      }
    }
    auto workers = WorkersLocked(kEveryForgotten, &snap.max_worker_number);
    if (!workers.ok()) return workers.status();
    snap.workers = *std::move(workers);
    return snap;
  }

  absl::StatusOr<std::optional<ResultRow>> GetResult(const std::string& key) override {
    std::lock_guard lock(mu_);
    auto q = Cached(
        "SELECT digest, curves_json, IFNULL(policy_digest, ''), created_ms, id FROM results WHERE key = ?");
    sqlite3_bind_text(q.get(), 1, key.data(), static_cast<int>(key.size()), SQLITE_TRANSIENT);
    const int rc = sqlite3_step(q.get());
    if (rc == SQLITE_DONE) return std::optional<ResultRow>();
    if (rc != SQLITE_ROW) return Error("reading a result");
    ResultRow r;
    r.key = key;
    r.digest = Text(q.get(), 0);
    r.curves_json = Text(q.get(), 1);
    r.policy_digest = Text(q.get(), 2);
    r.created_ms = sqlite3_column_int64(q.get(), 3);
    auto m = Cached("SELECT name, value FROM metrics WHERE result = ? ORDER BY name");
    sqlite3_bind_int64(m.get(), 1, sqlite3_column_int64(q.get(), 4));
    while (sqlite3_step(m.get()) == SQLITE_ROW)
      r.metrics[Text(m.get(), 0)] = sqlite3_column_double(m.get(), 1);
    return std::optional<ResultRow>(std::move(r));
  }

  absl::StatusOr<bool> HasResult(const std::string& key) override {
    std::lock_guard lock(mu_);
    return HasResultLocked(key);
  }

  // The many-key reads run in one read transaction: each statement on its own would
  // take and drop the database's shared lock (system calls) every time.
  absl::StatusOr<std::vector<bool>> HasResults(const std::vector<std::string>& keys) override {
    std::lock_guard lock(mu_);
    ReadTransaction txn(this);
    return ReadEach<bool>(keys, [&](const std::string& k) { return HasResultLocked(k); });
  }

  absl::StatusOr<std::string> GetJobConfig(int64_t job_id) override {
    std::lock_guard lock(mu_);
    return GetJobConfigLocked(job_id);
  }

  absl::StatusOr<std::vector<std::string>> GetJobConfigs(const std::vector<int64_t>& job_ids) override {
    std::lock_guard lock(mu_);
    ReadTransaction txn(this);
    return ReadEach<std::string>(job_ids, [&](int64_t id) { return GetJobConfigLocked(id); });
  }

  absl::StatusOr<std::map<int64_t, std::string>> GetSweepJobConfigs(int64_t sweep_id, int64_t first_id,
                                                                    int64_t last_id) override {
    std::lock_guard lock(mu_);
    Stmt q(db_, "SELECT id, config_json FROM jobs WHERE sweep_id = ? AND id BETWEEN ? AND ?");
    sqlite3_bind_int64(q.get(), 1, sweep_id);
    sqlite3_bind_int64(q.get(), 2, first_id);
    sqlite3_bind_int64(q.get(), 3, last_id);
    std::map<int64_t, std::string> out;
    int rc = 0;
    while ((rc = sqlite3_step(q.get())) == SQLITE_ROW)
      out[sqlite3_column_int64(q.get(), 0)] = Text(q.get(), 1);
    if (rc != SQLITE_DONE) return Error("reading jobs");
    return out;
  }

  absl::StatusOr<std::map<std::string, std::map<std::string, double>>> GetSweepMetrics(
      int64_t sweep_id, int64_t first_id, int64_t last_id) override {
    std::lock_guard lock(mu_);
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
      last->emplace(Text(q.get(), 1), sqlite3_column_double(q.get(), 2));
    }
    if (rc != SQLITE_DONE) return Error("reading metrics");
    return out;
  }

  absl::StatusOr<std::optional<std::string>> GetPolicy(const std::string& digest) override {
    std::lock_guard lock(mu_);
    auto q = Cached("SELECT json FROM policies WHERE digest = ?");
    sqlite3_bind_text(q.get(), 1, digest.data(), static_cast<int>(digest.size()), SQLITE_TRANSIENT);
    const int rc = sqlite3_step(q.get());
    if (rc == SQLITE_DONE) return std::optional<std::string>();
    if (rc != SQLITE_ROW) return Error("reading a policy");
    return std::optional<std::string>(Text(q.get(), 0));
  }

  absl::StatusOr<WorkerRows> GetWorkers(size_t forgotten_limit) override {
    std::lock_guard lock(mu_);
    auto n = Cached("SELECT COUNT(*) FROM workers WHERE forgotten_ms != 0");
    if (sqlite3_step(n.get()) != SQLITE_ROW) return Error("counting workers");
    const auto forgotten = static_cast<size_t>(sqlite3_column_int64(n.get(), 0));
    WorkerRows out;
    out.forgotten_left_out =
        static_cast<int64_t>(forgotten > forgotten_limit ? forgotten - forgotten_limit : 0);
    auto rows = WorkersLocked(out.forgotten_left_out);
    if (!rows.ok()) return rows.status();
    out.rows = *std::move(rows);
    return out;
  }

  absl::StatusOr<std::pair<int64_t, int64_t>> MaxIds() override {
    std::lock_guard lock(mu_);
    Stmt q(db_, "SELECT (SELECT IFNULL(MAX(id), 0) FROM sweeps), (SELECT IFNULL(MAX(id), 0) FROM jobs)");
    if (sqlite3_step(q.get()) != SQLITE_ROW) return Error("reading ids");
    return std::make_pair(sqlite3_column_int64(q.get(), 0), sqlite3_column_int64(q.get(), 1));
  }

  absl::Status Backup(const std::string& path) override {
    std::lock_guard lock(mu_);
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

 private:
  // A read transaction for the life of the object (mu_ held), if none is open: several
  // reads then share one snapshot and one round of locking.
  class ReadTransaction {
   public:
    explicit ReadTransaction(SqliteStore* s)
        : s_(sqlite3_get_autocommit(s->db_) != 0 && s->Exec("BEGIN").ok() ? s : nullptr) {}
    ~ReadTransaction() {
      if (s_ != nullptr) s_->Exec("COMMIT").IgnoreError();  // a read commits nothing
    }
    ReadTransaction(const ReadTransaction&) = delete;
    ReadTransaction& operator=(const ReadTransaction&) = delete;

   private:
    SqliteStore* s_;
  };

  absl::StatusOr<std::string> GetJobConfigLocked(int64_t job_id) {
    auto q = Cached("SELECT config_json FROM jobs WHERE id = ?");
    sqlite3_bind_int64(q.get(), 1, job_id);
    const int rc = sqlite3_step(q.get());
    if (rc == SQLITE_DONE) return absl::NotFoundError(Cat("no job ", job_id));
    if (rc != SQLITE_ROW) return Error("reading a job");
    return Text(q.get(), 0);
  }

  absl::StatusOr<bool> HasResultLocked(const std::string& key) {
    auto q = Cached("SELECT 1 FROM results WHERE key = ?");
    sqlite3_bind_text(q.get(), 1, key.data(), static_cast<int>(key.size()), SQLITE_TRANSIENT);
    const int rc = sqlite3_step(q.get());
    if (rc != SQLITE_ROW && rc != SQLITE_DONE) return Error("reading a result");
    return rc == SQLITE_ROW;
  }

  // The reads on the scheduling path are prepared once.
  StmtUse Cached(const char* sql) {
    auto& stmt = cache_[sql];
    if (!stmt) stmt = std::make_unique<Stmt>(db_, sql);
    return StmtUse(stmt->get());
  }

  static std::string Text(sqlite3_stmt* s, int col) {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(s, col));
    return p ? std::string(p, sqlite3_column_bytes(s, col)) : std::string();
  }

  absl::Status Error(const char* what) const {
    const int code = sqlite3_errcode(db_);
    const std::string msg = Cat("sqlite: ", what, ": ", sqlite3_errmsg(db_));
    if (code == SQLITE_FULL) return absl::ResourceExhaustedError(msg);
    if (code == SQLITE_BUSY || code == SQLITE_IOERR) return absl::UnavailableError(msg);
    return absl::InternalError(msg);
  }

  absl::Status Exec(const char* sql) {
    char* err = nullptr;
    if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
      const std::string msg = err ? err : "unknown error";
      sqlite3_free(err);
      const int code = sqlite3_errcode(db_);
      if (code == SQLITE_FULL) return absl::ResourceExhaustedError(Cat("sqlite: ", msg));
      return absl::InternalError(Cat("sqlite: ", msg));
    }
    return absl::OkStatus();
  }

  enum StmtId {
    kUpsertSweep,
    kUpsertJob,
    kUpdateJobKey,
    kInsertResult,
    kInsertMetric,
    kInsertPolicy,
    kUpsertWorker,
    kNumStmts
  };

  absl::Status Prepare() {
    static const char* const sql[kNumStmts] = {
        "INSERT INTO sweeps(id, name, source, yaml, priority, cancelled, created_ms) VALUES (?, ?, ?, ?, ?, "
        "?, ?) "
        "ON CONFLICT(id) DO UPDATE SET priority = excluded.priority, cancelled = excluded.cancelled",
        "INSERT INTO jobs(id, sweep_id, role, alice_job, config_json, key, state, attempts, lease_id, "
        "worker, "
        "lease_expiry_ms, reused, error, updated_ms) VALUES (?, ?, ?, NULLIF(?, 0), ?, ?, ?, ?, ?, ?, ?, ?, "
        "?, ?) "
        "ON CONFLICT(id) DO UPDATE SET state = excluded.state, attempts = excluded.attempts, "
        "lease_id = excluded.lease_id, worker = excluded.worker, lease_expiry_ms = excluded.lease_expiry_ms, "
        "reused = excluded.reused, error = excluded.error, updated_ms = excluded.updated_ms",
        // A job's key changes rarely (a Bob's, once her Alice's policy is known): set only
        // then. A key in the upsert's SET rewrites its jobs_by_key entry, a random leaf of
        // that index, with every lease and completion, even when the key is the same.
        "UPDATE jobs SET key = ?2 WHERE id = ?1 AND key <> ?2",
        "INSERT INTO results(key, digest, curves_json, policy_digest, created_ms) VALUES (?, ?, ?, NULLIF(?, "
        "''), ?) "
        "ON CONFLICT(key) DO NOTHING",
        "INSERT INTO metrics(result, name, value) VALUES (?, ?, ?) ON CONFLICT(result, name) DO NOTHING",
        "INSERT INTO policies(digest, json) VALUES (?, ?) ON CONFLICT(digest) DO NOTHING",
        "INSERT INTO workers(id, name, slots, registered_ms, last_seen_ms, completed, forgotten_ms) VALUES "
        "(?, ?, ?, ?, ?, ?, ?) "
        "ON CONFLICT(id) DO UPDATE SET name = excluded.name, slots = excluded.slots, "
        "last_seen_ms = excluded.last_seen_ms, completed = excluded.completed, "
        "forgotten_ms = excluded.forgotten_ms",
    };
    for (const char* s : sql) {
      stmts_.push_back(std::make_unique<Stmt>(db_, s));
      if (!stmts_.back()->ok()) return absl::InternalError(Cat("sqlite: prepare: ", sqlite3_errmsg(db_)));
    }
    return absl::OkStatus();
  }

  // Binds arguments 1..n (int64, int, bool, std::string) and steps once. Strings are bound
  // in place, not copied (a result's curves are ~20 KB): the bindings are cleared before
  // Run returns, so the statement never holds a pointer past its arguments' lifetime.
  template <class... Args>
  absl::Status Run(StmtId id, const Args&... args) {
    sqlite3_stmt* s = stmts_[id]->get();
    sqlite3_reset(s);
    int i = 0;
    (Bind(s, ++i, args), ...);
    const int rc = sqlite3_step(s);
    sqlite3_reset(s);
    absl::Status st = rc == SQLITE_DONE ? absl::OkStatus() : Error("write");  // before anything else
    sqlite3_clear_bindings(s);
    return st;
  }
  static void Bind(sqlite3_stmt* s, int i, int64_t v) { sqlite3_bind_int64(s, i, v); }
  static void Bind(sqlite3_stmt* s, int i, int32_t v) { sqlite3_bind_int(s, i, v); }
  static void Bind(sqlite3_stmt* s, int i, bool v) { sqlite3_bind_int(s, i, v ? 1 : 0); }
  static void Bind(sqlite3_stmt* s, int i, double v) { sqlite3_bind_double(s, i, v); }
  static void Bind(sqlite3_stmt* s, int i, const std::string& v) {
    sqlite3_bind_text(s, i, v.data(), static_cast<int>(v.size()), SQLITE_STATIC);
  }

  absl::Status ApplyLocked(const Batch& b) {
    for (const auto& r : b.sweeps) {
      if (auto st = Run(kUpsertSweep, r.id, r.name, r.source, r.yaml, r.priority, r.cancelled, r.created_ms);
          !st.ok()) {
        return st;
      }
    }
    for (const auto& [digest, json] : b.policies) {
      if (auto st = Run(kInsertPolicy, digest, json); !st.ok()) return st;
    }
    for (const auto& r : b.results) {
      if (auto st = Run(kInsertResult, r.key, r.digest, r.curves_json, r.policy_digest, r.created_ms);
          !st.ok()) {
        return st;
      }
      if (sqlite3_changes(db_) == 0) continue;  // recorded before: the first result's metrics stay
      const int64_t id = sqlite3_last_insert_rowid(db_);
      for (const auto& [name, value] : r.metrics) {
        if (auto st = Run(kInsertMetric, id, name, value); !st.ok()) return st;
      }
    }
    for (const auto& r : b.jobs) {
      const int64_t last_insert = sqlite3_last_insert_rowid(db_);
      if (auto st = Run(kUpsertJob, r.id, r.sweep_id, r.role, r.alice_job, r.config_json, r.key,
                        static_cast<int32_t>(r.state), r.attempts, r.lease_id, r.worker, r.lease_expiry_ms,
                        r.reused, r.error, r.updated_ms);
          !st.ok()) {
        return st;
      }
      // A row just inserted has its key; an upsert that updated leaves the last inserted
      // rowid as it was (so when it was this job's already, the key is set to be sure).
      const bool inserted = last_insert != r.id && sqlite3_last_insert_rowid(db_) == r.id;
      if (inserted) continue;
      if (auto st = Run(kUpdateJobKey, r.id, r.key); !st.ok()) return st;
    }
    for (const auto& r : b.workers) {
      if (auto st = Run(kUpsertWorker, r.id, r.name, r.slots, r.registered_ms, r.last_seen_ms, r.completed,
                        r.forgotten_ms);
          !st.ok()) {
        return st;
      }
    }
    return absl::OkStatus();
  }

  // The worker rows in registration order but for the first `skip_forgotten` forgotten
  // ones (kEveryForgotten: the tracked ones only); `max_number`, if given, gets the
  // highest WorkerNumber of every row, those left out included. Rows left out are stepped
  // over, never kept.
  static constexpr int64_t kEveryForgotten = INT64_MAX;
  absl::StatusOr<std::vector<WorkerRow>> WorkersLocked(int64_t skip_forgotten,
                                                       int64_t* max_number = nullptr) {
    std::vector<WorkerRow> out;
    auto q = Cached(
        "SELECT id, name, slots, registered_ms, last_seen_ms, completed, forgotten_ms FROM workers "
        "ORDER BY registered_ms, id");
    int rc = SQLITE_ROW;
    while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
      if (max_number != nullptr) {
        const auto* id = reinterpret_cast<const char*>(sqlite3_column_text(q.get(), 0));
        if (id != nullptr) *max_number = std::max(*max_number, WorkerNumber(id));
      }
      if (skip_forgotten > 0 && sqlite3_column_int64(q.get(), 6) != 0) {
        --skip_forgotten;
        continue;
      }
      WorkerRow r;
      r.id = Text(q.get(), 0);
      r.name = Text(q.get(), 1);
      r.slots = sqlite3_column_int(q.get(), 2);
      r.registered_ms = sqlite3_column_int64(q.get(), 3);
      r.last_seen_ms = sqlite3_column_int64(q.get(), 4);
      r.completed = sqlite3_column_int64(q.get(), 5);
      r.forgotten_ms = sqlite3_column_int64(q.get(), 6);
      out.push_back(std::move(r));
    }
    if (rc != SQLITE_DONE) return Error("reading workers");
    return out;
  }

  // Passive checkpoints on a connection of their own: they copy what readers no longer
  // need and never block the writer. One runs once writes pause for kQuiet, or kEvery
  // after the first commit it would cover while they go on: so the WAL is already copied
  // (and fsynced) when a sweep's last result is in, and closing the database has nothing
  // left to do. When no work is left (CheckpointSoon(true)) it is a truncating one
  // instead, which holds writers off while it copies. If the second connection cannot be
  // opened, the writer keeps SQLite's automatic checkpoints.
  void StartCheckpointer(const std::string& path) {
    if (sqlite3_open_v2(path.c_str(), &checkpoint_db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX,
                        nullptr) != SQLITE_OK) {
      sqlite3_close_v2(checkpoint_db_);
      checkpoint_db_ = nullptr;
      return;
    }
    sqlite3_busy_timeout(checkpoint_db_, 1000);
    // A connection checkpoints only once it has read the database and so knows it is in
    // WAL mode; until then sqlite3_wal_checkpoint_v2 succeeds and does nothing.
    if (sqlite3_exec(checkpoint_db_, "PRAGMA journal_mode", nullptr, nullptr, nullptr) != SQLITE_OK) {
      sqlite3_close_v2(checkpoint_db_);
      checkpoint_db_ = nullptr;
      return;
    }
    sqlite3_wal_autocheckpoint(db_, 0);
    checkpointer_ = std::thread([this] {
      NameThisThread("tells-ckpt");
      constexpr auto kQuiet = std::chrono::milliseconds(100);
      constexpr auto kEvery = std::chrono::milliseconds(1000);
      std::unique_lock lock(checkpoint_mu_);
      while (true) {
        checkpoint_cv_.wait(lock, [&] { return stop_ || commits_ > checkpointed_; });
        const auto first = std::chrono::steady_clock::now();
        while (!stop_) {
          const int64_t seen = commits_;
          if (soon_) break;
          checkpoint_cv_.wait_for(lock, kQuiet, [&] { return stop_ || soon_; });
          if (soon_ || commits_ == seen || std::chrono::steady_clock::now() - first >= kEvery) break;
        }
        if (stop_) return;
        soon_ = false;
        const bool truncate = std::exchange(truncate_, false);
        checkpointed_ = commits_;
        lock.unlock();
        // The bulk is copied while the writer goes on. But the WAL starts over from its
        // beginning only if a write transaction begins with every frame copied, which,
        // under steady writes, never happens by itself: the WAL would grow without end.
        // So the few frames written meanwhile are copied with writes held (every use of
        // db_ is under mu_), and the next transaction rewinds the WAL.
        int wal_frames = 0, copied = 0;
        int rc = SQLITE_BUSY;
        if (truncate) {
          // Nothing is left to run: one checkpoint copies the rest (holding writers off
          // meanwhile; none are expected), syncs once and truncates the WAL's file, whose
          // blocks would otherwise be freed in the coordinator's shutdown (which deletes
          // it). Not under mu_: clients reading their results go on. If a writer keeps it
          // out, it does what it can and the ordinary passes below follow.
          rc = sqlite3_wal_checkpoint_v2(checkpoint_db_, nullptr, SQLITE_CHECKPOINT_TRUNCATE, &wal_frames,
                                         &copied);
        }
        if (rc == SQLITE_BUSY) {
          rc = sqlite3_wal_checkpoint_v2(checkpoint_db_, nullptr, SQLITE_CHECKPOINT_PASSIVE, &wal_frames,
                                         &copied);
          if (rc == SQLITE_OK && wal_frames >= 0) {
            std::lock_guard writes(mu_);
            rc = sqlite3_wal_checkpoint_v2(checkpoint_db_, nullptr, SQLITE_CHECKPOINT_PASSIVE, &wal_frames,
                                           &copied);
          }
        }
        if (rc != SQLITE_OK || wal_frames < 0) {  // -1: not in WAL mode after all
          sqlite3_wal_autocheckpoint(db_, 1000);  // the writer checkpoints again, as by default
          return;
        }
        lock.lock();
      }
    });
  }

  std::mutex mu_;
  sqlite3* db_ = nullptr;
  sqlite3* checkpoint_db_ = nullptr;
  std::thread checkpointer_;
  std::mutex checkpoint_mu_;
  std::condition_variable checkpoint_cv_;
  bool stop_ = false;         // guarded by checkpoint_mu_
  bool soon_ = false;         // CheckpointSoon was called; checkpoint_mu_
  bool truncate_ = false;     // ... with idle; checkpoint_mu_
  int64_t commits_ = 0;       // guarded by checkpoint_mu_
  int64_t checkpointed_ = 0;  // commits_ when the last checkpoint started; checkpoint_mu_
  std::vector<std::unique_ptr<Stmt>> stmts_;
  std::map<std::string, std::unique_ptr<Stmt>> cache_;
};

}  // namespace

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

std::string SqliteMigrationForTest(int version) {
  return version >= 1 && version <= kSchemaVersion ? kMigrations[version - 1] : "";
}

absl::StatusOr<std::unique_ptr<Store>> OpenSqliteStore(const std::string& path,
                                                       const SqliteOptions& options) {
  auto store = std::make_unique<SqliteStore>();
  if (auto st = store->Open(path, options); !st.ok()) return st;
  return std::unique_ptr<Store>(std::move(store));
}

}  // namespace tells
