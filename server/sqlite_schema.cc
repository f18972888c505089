#include "server/sqlite_schema.h"

#include "common/base/status.h"
#include "common/base/strings.h"
#include "nlohmann/json.hpp"
#include "server/sqlite_util.h"
#include "tells/v1/result.pb.h"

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
    // 4: curves and policies are stored as the messages results carry (tells.v1.Curves,
    // tells.v1.Policy) instead of JSON text; ConvertToMessages fills the new columns in
    // between this and kDropJsonColumns.
    R"sql(
ALTER TABLE results ADD COLUMN curves BLOB NOT NULL DEFAULT x'';
ALTER TABLE policies ADD COLUMN policy BLOB NOT NULL DEFAULT x'';
)sql",
    // 5: a worker's identity is bound to its registration (the SHA-256 of the secret it
    // was given), and a worker whose result two others contradicted is quarantined; a
    // sweep has the owner that submitted it and the client's request id, so that a
    // retried submit finds the sweep its first try made; a job's result may be verified
    // by a second run on another worker.
    R"sql(
ALTER TABLE workers ADD COLUMN secret_sha256 TEXT NOT NULL DEFAULT '';
ALTER TABLE workers ADD COLUMN quarantined_ms INTEGER NOT NULL DEFAULT 0;
ALTER TABLE workers ADD COLUMN quarantine_reason TEXT NOT NULL DEFAULT '';
ALTER TABLE jobs ADD COLUMN verified INTEGER NOT NULL DEFAULT 0;
ALTER TABLE sweeps ADD COLUMN owner TEXT NOT NULL DEFAULT '';
ALTER TABLE sweeps ADD COLUMN request_id TEXT NOT NULL DEFAULT '';
)sql",
    // 6: a job may be an observer's. SQLite cannot change a CHECK constraint in place, so
    // the jobs table is made again, rows in id order (an Alice before those who follow her);
    // its reference to itself names the new table, which the rename carries along.
    R"sql(
PRAGMA defer_foreign_keys = ON;
CREATE TABLE jobs_v6(
  id INTEGER PRIMARY KEY,
  sweep_id INTEGER NOT NULL REFERENCES sweeps(id),
  role TEXT NOT NULL CHECK (role IN ('alice', 'bob', 'observer')),
  alice_job INTEGER REFERENCES jobs_v6(id),
  config_json TEXT NOT NULL,
  key TEXT NOT NULL,
  state INTEGER NOT NULL CHECK (state BETWEEN 1 AND 6),
  attempts INTEGER NOT NULL,
  lease_id INTEGER NOT NULL,
  worker TEXT NOT NULL,
  lease_expiry_ms INTEGER NOT NULL,
  reused INTEGER NOT NULL,
  error TEXT NOT NULL,
  updated_ms INTEGER NOT NULL,
  verified INTEGER NOT NULL DEFAULT 0);
INSERT INTO jobs_v6(id, sweep_id, role, alice_job, config_json, key, state, attempts, lease_id, worker,
                    lease_expiry_ms, reused, error, updated_ms, verified)
  SELECT id, sweep_id, role, alice_job, config_json, key, state, attempts, lease_id, worker,
         lease_expiry_ms, reused, error, updated_ms, verified FROM jobs ORDER BY id;
DROP TABLE jobs;
ALTER TABLE jobs_v6 RENAME TO jobs;
CREATE INDEX jobs_by_sweep ON jobs(sweep_id);
CREATE INDEX jobs_by_key ON jobs(key);
)sql",
};
constexpr int kSchemaVersion = static_cast<int>(sizeof(kMigrations) / sizeof(kMigrations[0]));

// The schema at kSchemaVersion, which a new database gets in one step instead of every
// migration in turn. It repeats tables of the first migration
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
  created_ms INTEGER NOT NULL,
  owner TEXT NOT NULL DEFAULT '',
  request_id TEXT NOT NULL DEFAULT '');
CREATE TABLE policies(
  digest TEXT PRIMARY KEY,
  policy BLOB NOT NULL DEFAULT x'');
CREATE TABLE jobs(
  id INTEGER PRIMARY KEY,
  sweep_id INTEGER NOT NULL REFERENCES sweeps(id),
  role TEXT NOT NULL CHECK (role IN ('alice', 'bob', 'observer')),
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
  updated_ms INTEGER NOT NULL,
  verified INTEGER NOT NULL DEFAULT 0);
CREATE INDEX jobs_by_sweep ON jobs(sweep_id);
CREATE INDEX jobs_by_key ON jobs(key);
CREATE TABLE workers(
  id TEXT PRIMARY KEY,
  name TEXT NOT NULL,
  slots INTEGER NOT NULL,
  registered_ms INTEGER NOT NULL,
  last_seen_ms INTEGER NOT NULL,
  completed INTEGER NOT NULL,
  forgotten_ms INTEGER NOT NULL DEFAULT 0,
  secret_sha256 TEXT NOT NULL DEFAULT '',
  quarantined_ms INTEGER NOT NULL DEFAULT 0,
  quarantine_reason TEXT NOT NULL DEFAULT '');
CREATE TABLE results(
  id INTEGER PRIMARY KEY,
  key TEXT NOT NULL UNIQUE,
  digest TEXT NOT NULL,
  policy_digest TEXT REFERENCES policies(digest),
  created_ms INTEGER NOT NULL,
  curves BLOB NOT NULL DEFAULT x'');
CREATE TABLE metrics(
  result INTEGER NOT NULL REFERENCES results(id),
  name TEXT NOT NULL,
  value REAL NOT NULL,
  PRIMARY KEY (result, name)) WITHOUT ROWID;
)sql";

// Migration 4's second half, once the rows are converted.
const char* const kDropJsonColumns = R"sql(
ALTER TABLE results DROP COLUMN curves_json;
ALTER TABLE policies DROP COLUMN json;
)sql";

// A curves object {name: [values]} as a serialized tells.v1.Curves.
std::string CurvesMessage(const std::string& text) {
  const auto j = nlohmann::ordered_json::parse(text, nullptr, /*allow_exceptions=*/false);
  v1::Curves out;
  if (j.is_object()) {
    for (const auto& [name, values] : j.items()) {
      v1::Curve* c = out.add_curves();
      c->set_name(name);
      if (!values.is_array()) continue;
      for (const auto& v : values) c->add_values(v.is_number() ? v.get<float>() : 0.0f);
    }
  }
  return out.SerializeAsString();
}

// A policy object {"game", "width", "height", "holdings", "goals", "digest", "pi"} as a
// serialized tells.v1.Policy.
std::string PolicyMessage(const std::string& text) {
  const auto j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  v1::Policy p;
  if (j.is_object()) {
    p.set_game(j.value("game", ""));
    p.set_width(j.value("width", 0));
    p.set_height(j.value("height", 0));
    p.set_holdings(j.value("holdings", 1));
    p.set_digest(j.value("digest", ""));
    if (j.contains("goals") && j["goals"].is_array()) {
      for (const auto& g : j["goals"]) p.add_goals(g.is_number_integer() ? g.get<int>() : 0);
    }
    if (j.contains("pi") && j["pi"].is_array()) {
      for (const auto& rows : j["pi"]) {
        for (const auto& row : rows) {
          for (const auto& v : row) p.add_pi(v.is_number() ? v.get<double>() : 0.0);
        }
      }
    }
  }
  return p.SerializeAsString();
}

// Rewrites one table's JSON column as its message column, row by row.
absl::Status Convert(sqlite3* db, const char* select, const char* update,
                     std::string (*convert)(const std::string&)) {
  Stmt read(db, select);
  Stmt write(db, update);
  if (!read.ok() || !write.ok()) return SqliteError(db, "migration 4");
  int rc = 0;
  while ((rc = sqlite3_step(read.get())) == SQLITE_ROW) {
    const std::string message = convert(ColumnText(read.get(), 1));
    BindBlob(write.get(), 1, message);
    sqlite3_bind_value(write.get(), 2, sqlite3_column_value(read.get(), 0));
    const int wrc = sqlite3_step(write.get());
    sqlite3_reset(write.get());
    if (wrc != SQLITE_DONE) return SqliteError(db, "migration 4");
  }
  return rc == SQLITE_DONE ? absl::OkStatus() : SqliteError(db, "migration 4");
}

absl::Status ConvertToMessages(sqlite3* db) {
  RETURN_IF_ERROR(Convert(db, "SELECT id, curves_json FROM results",
                          "UPDATE results SET curves = ?1 WHERE id = ?2", CurvesMessage));
  RETURN_IF_ERROR(Convert(db, "SELECT digest, json FROM policies",
                          "UPDATE policies SET policy = ?1 WHERE digest = ?2", PolicyMessage));
  return SqliteExec(db, kDropJsonColumns);
}

// One transaction runs `step` and sets the schema version to `to`.
template <class Step>
absl::Status InTransaction(sqlite3* db, const std::string& path, int to, Step step) {
  RETURN_IF_ERROR(SqliteExec(db, "BEGIN IMMEDIATE"));
  absl::Status st = step();
  if (st.ok()) st = SqliteExec(db, Cat("PRAGMA user_version=", to).c_str());
  if (!st.ok()) {
    SqliteExec(db, "ROLLBACK").IgnoreError();
    return absl::InternalError(Cat(path, ": migration to schema version ", to, " failed: ", MessageOf(st)));
  }
  return SqliteExec(db, "COMMIT");
}

}  // namespace

absl::Status MigrateSchema(sqlite3* db, const std::string& path) {
  int version = 0;
  {
    Stmt v(db, "PRAGMA user_version");
    if (sqlite3_step(v.get()) == SQLITE_ROW) version = sqlite3_column_int(v.get(), 0);
  }
  if (version > kSchemaVersion) {
    return absl::FailedPreconditionError(Cat(path, ": database schema version ", version,
                                             " is newer than this coordinator's (", kSchemaVersion, ")"));
  }
  if (version == 0) return InTransaction(db, path, kSchemaVersion, [&] { return SqliteExec(db, kSchema); });
  for (int v = version; v < kSchemaVersion; ++v) {
    RETURN_IF_ERROR(InTransaction(db, path, v + 1, [&] {
      RETURN_IF_ERROR(SqliteExec(db, kMigrations[v]));
      return v + 1 == 4 ? ConvertToMessages(db) : absl::OkStatus();
    }));
  }
  return absl::OkStatus();
}

std::string SqliteMigrationForTest(int version) {
  return version >= 1 && version <= 3 ? kMigrations[version - 1] : "";
}

}  // namespace tells
