// What only the SQLite store does: schema and migrations, pragmas, indexes, the page
// cache, backups and checkpoints.
#include "server/store.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cctype>
#include <chrono>
#include <filesystem>
#include <thread>

#include "common/base/sha256.h"
#include "common/base/strings.h"
#include "common/job/result.h"
#include "server/sqlite_schema.h"
#include "tests/unit/store_helpers.h"

namespace tells {
namespace {

// The first column of every row `sql` gives, as text, read with SQLite's own VFS.
std::vector<std::string> Column(sqlite3* db, const char* sql) {
  std::vector<std::string> out;
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2(db, sql, -1, &st, nullptr);
  while (sqlite3_step(st) == SQLITE_ROW) {
    const auto* t = sqlite3_column_text(st, 0);
    out.emplace_back(t ? reinterpret_cast<const char*>(t) : "");
  }
  sqlite3_finalize(st);
  return out;
}

TEST(SqliteStore, SchemaVersionAndPragmas) {
  const std::string path = FreshDbPath("schema");
  { auto s = *OpenSqliteStore(path); }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  EXPECT_EQ(Column(db, "PRAGMA user_version"), std::vector<std::string>{"6"});
  EXPECT_EQ(Column(db, "PRAGMA journal_mode"), std::vector<std::string>{"wal"});
  EXPECT_EQ(Column(db, "PRAGMA integrity_check"), std::vector<std::string>{"ok"});
  // A file from a newer coordinator is refused rather than damaged.
  sqlite3_exec(db, "PRAGMA user_version=99", nullptr, nullptr, nullptr);
  sqlite3_close(db);
  auto newer = OpenSqliteStore(path);
  EXPECT_EQ(newer.status().code(), absl::StatusCode::kFailedPrecondition);
}

// A new database gets the current schema in one step; an old one gets the migrations.
// Both must end the same: every table, column, constraint and index, as SQLite stores
// their definitions (quotes and spacing aside: a renamed table's name is quoted).
TEST(SqliteStore, ANewDatabaseHasTheSchemaTheMigrationsMake) {
  auto schema_of = [](const std::string& path) {
    sqlite3* db = nullptr;
    EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
    std::vector<std::string> out = Column(db, "PRAGMA user_version");
    for (const std::string& row :
         Column(db,
                "SELECT type || ' ' || name || ' on ' || tbl_name || ': ' || coalesce(sql, '') "
                "FROM sqlite_master ORDER BY type, name")) {
      std::string flat;
      for (char c : row) {
        if (c == '"') continue;
        if (std::isspace(static_cast<unsigned char>(c))) {
          if (!flat.empty() && flat.back() != ' ') flat += ' ';
          continue;
        }
        flat += c;
      }
      out.push_back(flat);
    }
    sqlite3_close(db);
    return out;
  };
  const std::string fresh = FreshDbPath("schema_new");
  { ASSERT_TRUE(OpenSqliteStore(fresh).ok()); }
  const std::string old = FreshDbPath("schema_migrated");
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(old.c_str(), &db), SQLITE_OK);
    const std::string v1 = SqliteMigrationForTest(1) + "PRAGMA user_version=1;";
    ASSERT_EQ(sqlite3_exec(db, v1.c_str(), nullptr, nullptr, nullptr), SQLITE_OK);
    sqlite3_close(db);
  }
  {
    auto opened = OpenSqliteStore(old);
    ASSERT_TRUE(opened.ok()) << opened.status();
  }
  const auto made = schema_of(fresh);
  const auto migrated = schema_of(old);
  ASSERT_GT(made.size(), 10u);  // the version, 7 tables, their indexes
  EXPECT_EQ(made, migrated);
}

TEST(SqliteStore, AJobsStateChangeLeavesTheKeyIndexAlone) {
  // Every lease and completion rewrites job rows. With the key among the columns an
  // update sets, SQLite rewrites each row's jobs_by_key entry, a random leaf of that index
  // (keys are hashes), even when the key is the same: ~30 more WAL frames for these 32
  // jobs, whose rows themselves fill ~3 pages.
  const std::string path = FreshDbPath("key_index");
  auto s = *OpenSqliteStore(path, SqliteOptions{.checkpoints = false});
  Batch sweep = SweepWithJobs(1, 1, 4000);
  for (auto& j : sweep.jobs) j.key = Sha256Hex(j.key);  // spread over the index, like real keys
  ASSERT_TRUE(s->Apply(sweep).ok());
  Batch leases;
  for (int i = 100; i < 132; ++i) {
    JobRow j = sweep.jobs[i];
    j.state = JobState::kLeased;
    j.lease_id = i;
    j.worker = "w-1";
    leases.jobs.push_back(j);
  }
  const uint64_t before = WalFrames(path);
  ASSERT_TRUE(s->Apply(leases).ok());
  const uint64_t frames = WalFrames(path) - before;
  EXPECT_LE(frames, 8u);
  EXPECT_EQ(s->Load()->jobs[131].state, JobState::kLeased);
}

// A submit that dirties more pages than the page cache holds spills them to the WAL
// before it commits, and writes them again at the commit: a bigger cache
// (`--db-cache-mb`) writes each page once.
TEST(SqliteStore, ABiggerPageCacheKeepsABigSubmitFromSpilling) {
  auto spills_for = [](int cache_mb) -> int64_t {
    auto s = OpenSqliteStore(FreshDbPath(Cat("cache_", cache_mb)), SqliteOptions{.cache_mb = cache_mb});
    EXPECT_TRUE(s.ok()) << s.status();
    if (!s.ok()) return 0;
    for (int64_t sweep = 1; sweep <= 2; ++sweep) {
      Batch b = SweepWithJobs(sweep, 1 + (sweep - 1) * 20000, 20000);
      for (auto& j : b.jobs) j.key = Sha256Hex(j.key);  // spread over the index, like real keys
      EXPECT_TRUE((*s)->Apply(b).ok());
    }
    return (*s)->CacheSpills();
  };
  const int64_t spilled = spills_for(0);
  const int64_t once = spills_for(64);
  std::printf("pages spilled by two 20,000-job submits: %lld with the default cache, %lld with 64 MB\n",
              static_cast<long long>(spilled), static_cast<long long>(once));
  EXPECT_GT(spilled, 0);
  EXPECT_EQ(once, 0);
}

TEST(SqliteStore, AVersion1DatabaseIsMigratedWithEveryResultAndMetric) {
  // Schema 2 keys metrics by an integer result id instead of the result's key.
  const std::string path = FreshDbPath("v1");
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  auto exec = [&](const std::string& sql) {
    char* err = nullptr;
    const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err);
    EXPECT_EQ(rc, SQLITE_OK) << (err ? err : "") << "\n" << sql;
    sqlite3_free(err);
  };
  // A policy as version 3 stored it: PolicyJson's text.
  const GamePtr nav = *Game::Builtin("nav5x5");
  std::vector<double> pi(static_cast<size_t>(nav->num_goals()) * nav->num_states() * kNumActions, 0.2);
  pi[0] = 0.6;
  pi[1] = 0.0;
  const v1::Policy policy = PolicyMessage(*nav, pi);
  exec(SqliteMigrationForTest(1));
  exec(
      "INSERT INTO sweeps VALUES (1, 's', 's.yaml', 'name: s', 0, 0, 1000);"
      "INSERT INTO jobs VALUES (1, 1, 'alice', NULL, '{}', 'k1', 4, 1, 0, '', 0, 0, '', 1000),"
      " (2, 1, 'alice', NULL, '{}', 'k2', 4, 1, 0, '', 0, 0, '', 1000);"
      "INSERT INTO policies VALUES ('p1', '" +
      PolicyJson(policy).dump() +
      "');"
      "INSERT INTO results VALUES ('k2', 'd2', '{}', NULL, 6), ('k1', 'd1', '{\"step\": [10, 20], \"c\": [1, "
      "0.1234567]}', 'p1', 5);"
      "INSERT INTO metrics VALUES ('k1', 'm', 1.5), ('k1', 'n', 0.1), ('k2', 'm', 2.5);"
      "INSERT INTO workers VALUES ('w-1', 'w', 2, 10, 20, 1);"
      "PRAGMA user_version=1;");
  sqlite3_close(db);

  auto s = OpenSqliteStore(path);
  ASSERT_TRUE(s.ok()) << s.status();
  auto k1 = (*s)->GetResult("k1");
  ASSERT_TRUE(k1.ok() && k1->has_value());
  EXPECT_EQ((*k1)->digest, "d1");
  // Curves and policies are messages now, with every value.
  v1::Curves curves;
  ASSERT_TRUE(curves.ParseFromString((*k1)->curves));
  ASSERT_EQ(curves.curves_size(), 2);
  EXPECT_EQ(curves.curves(0).name(), "step");
  EXPECT_EQ(curves.curves(1).name(), "c");
  EXPECT_EQ(curves.curves(1).values(1), 0.1234567f);
  const auto stored = (*s)->GetPolicy("p1");
  ASSERT_TRUE(stored.ok() && stored->has_value());
  v1::Policy migrated;
  ASSERT_TRUE(migrated.ParseFromString(**stored));
  EXPECT_EQ(migrated.SerializeAsString(), policy.SerializeAsString());
  EXPECT_EQ((*k1)->policy_digest, "p1");
  EXPECT_EQ((*k1)->metrics, (std::map<std::string, double>{{"m", 1.5}, {"n", 0.1}}));  // exact
  auto metrics = (*s)->GetSweepMetrics(1, 1, 2);
  ASSERT_TRUE(metrics.ok());
  EXPECT_EQ(metrics->size(), 2u);
  EXPECT_EQ(metrics->at("k2"), (std::map<std::string, double>{{"m", 2.5}}));
  // New results go in beside the migrated ones.
  Batch b;
  b.results.push_back(ResultRow{"k3", "d3", {{"m", 3.5}}, "{}", "p1", 7});
  ASSERT_TRUE((*s)->Apply(b).ok());
  s->reset();
  auto again = *OpenSqliteStore(path);
  EXPECT_EQ((*again->GetResult("k3"))->metrics, (std::map<std::string, double>{{"m", 3.5}}));
  EXPECT_EQ((*again->GetResult("k2"))->created_ms, 6);
  // Schema 3: its workers are still tracked (not forgotten).
  const auto listed = again->GetWorkers(100);
  ASSERT_TRUE(listed.ok());
  ASSERT_EQ(listed->rows.size(), 1u);
  EXPECT_EQ(listed->rows[0].completed, 1);
  EXPECT_EQ(listed->rows[0].forgotten_ms, 0);
  again.reset();

  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  EXPECT_EQ(Column(db, "PRAGMA user_version"), std::vector<std::string>{"6"});
  EXPECT_EQ(Column(db, "PRAGMA integrity_check"), std::vector<std::string>{"ok"});
  EXPECT_TRUE(Column(db, "PRAGMA foreign_key_check").empty());
  EXPECT_EQ(Column(db, "SELECT \"table\" FROM pragma_foreign_key_list('metrics')"),
            std::vector<std::string>{"results"});
  EXPECT_EQ(
      Column(db, "SELECT r.key || ':' || m.name FROM metrics m JOIN results r ON r.id = m.result ORDER BY 1"),
      (std::vector<std::string>{"k1:m", "k1:n", "k2:m", "k3:m"}));
  sqlite3_close(db);
}

TEST(SqliteStore, BackupIsAConsistentCopy) {
  const std::string path = FreshDbPath("backup_src");
  const std::string copy = FreshDbPath("backup_copy");
  auto s = *OpenSqliteStore(path);
  ASSERT_TRUE(s->Apply(SweepWithJobs(1, 1, 5)).ok());
  ASSERT_TRUE(s->Backup(copy).ok());
  auto c = *OpenSqliteStore(copy);
  EXPECT_EQ(c->Load()->jobs.size(), 5u);
}

TEST(SqliteStore, TheWalIsCheckpointedInTheBackgroundWhileTheStoreIsOpen) {
  // The writer does not checkpoint (the checkpointer thread does): without it the WAL
  // would grow forever and the database file would stay at its first page.
  const std::string path = FreshDbPath("checkpoint");
  auto s = *OpenSqliteStore(path);
  const auto before = std::filesystem::file_size(path);
  for (int i = 0; i < 20; ++i) ASSERT_TRUE(s->Apply(SweepWithJobs(i + 1, 1000 * i + 1, 200)).ok());
  // Checked for up to 10 s; a checkpoint runs 100 ms after writes pause.
  bool copied = false;
  for (int i = 0; i < 200 && !copied; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    copied = std::filesystem::file_size(path) > before + 100 * 1024;
  }
  EXPECT_TRUE(copied) << "database file still " << std::filesystem::file_size(path) << " bytes";
  EXPECT_EQ(s->Load()->jobs.size(), 4000u);
}

TEST(SqliteStore, UnderSteadyWritesTheWalStartsOverInsteadOfGrowing) {
  // A checkpoint that runs beside the writer never finds every frame copied, and the WAL
  // rewinds only then: the checkpointer copies the last frames with writes held.
  const std::string path = FreshDbPath("steady");
  auto s = *OpenSqliteStore(path);
  ASSERT_TRUE(s->Apply(SweepWithJobs(1, 1, 1)).ok());
  const std::string curves(40 * 1024, 'x');  // ~40 KB a result, one commit every ~5 ms
  auto wal_size = [&] {
    std::error_code ec;
    const uintmax_t n = std::filesystem::file_size(path + "-wal", ec);
    return ec ? uintmax_t{0} : n;
  };
  constexpr int kCommits = 1000;  // >= 5 s: at least four checkpoints (one a second at most)
  uintmax_t largest = 0;
  uintmax_t per_commit = 0;  // what one commit appends (pages of the result and its indexes)
  for (int i = 0; i < kCommits; ++i) {
    Batch b;
    b.results.push_back(ResultRow{"r" + std::to_string(i), "d", {{"m", 1.0}}, "\"" + curves + "\"", "", 5});
    const uintmax_t before = wal_size();
    ASSERT_TRUE(s->Apply(b).ok());
    if (i == 0) per_commit = wal_size() - before;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));  // never quiet for 100 ms
    largest = std::max(largest, wal_size());
  }
  ASSERT_GT(per_commit, curves.size());
  // A WAL that never started over would hold every commit (without the fix: all of it).
  EXPECT_LT(largest, kCommits * per_commit / 2)
      << "the WAL grew to " << largest << " bytes, " << largest / per_commit << " commits of " << per_commit;
  EXPECT_TRUE(*s->HasResult("r999"));
}

TEST(SqliteStore, ACheckpointWithNoWorkLeftTruncatesTheWal) {
  // CheckpointSoon(true) comes when nothing is left to run: the WAL's file is cut back to
  // nothing then, so that closing the store (which deletes it) has no blocks to free; a
  // checkpoint while work goes on keeps the file for the writes that follow.
  const std::string path = FreshDbPath("idle");
  auto s = *OpenSqliteStore(path);
  const std::string curves(40 * 1024, 'x');
  auto wal_size = [&] {
    std::error_code ec;
    const uintmax_t n = std::filesystem::file_size(path + "-wal", ec);
    return ec ? uintmax_t{0} : n;
  };
  auto write_results = [&](int from) {
    Batch b;
    for (int i = from; i < from + 20; ++i) {
      b.results.push_back(ResultRow{"r" + std::to_string(i), "d", {{"m", 1.0}}, "\"" + curves + "\"", "", 5});
    }
    ASSERT_TRUE(s->Apply(b).ok());
  };
  // Waits up to 5 s for the WAL's size to satisfy `done`.
  auto wait_for = [&](auto done) {
    for (int i = 0; i < 100 && !done(wal_size()); ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    return wal_size();
  };
  ASSERT_TRUE(s->Apply(SweepWithJobs(1, 1, 1)).ok());
  write_results(0);
  const uintmax_t grown = wal_size();
  ASSERT_GT(grown, 20 * curves.size());
  s->CheckpointSoon(false);
  // A passive checkpoint leaves the file as large as it was (the next commits reuse it).
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(wal_size(), grown);
  write_results(100);
  s->CheckpointSoon(true);
  EXPECT_EQ(wait_for([](uintmax_t n) { return n == 0; }), 0u);
  // The store goes on: later commits grow the WAL again, and everything reads back.
  write_results(200);
  EXPECT_GT(wal_size(), 0u);
  EXPECT_TRUE(*s->HasResult("r19"));
  EXPECT_TRUE(*s->HasResult("r119"));
  EXPECT_TRUE(*s->HasResult("r219"));
}

}  // namespace
}  // namespace tells
