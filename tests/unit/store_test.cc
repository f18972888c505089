// One contract suite for both stores (STYLE.md: Ray's store_client_test_base).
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

namespace tells {
namespace {

// A database path in the test directory, with no file, WAL or shared memory of an
// earlier run left at it.
std::string FreshDbPath(const std::string& name) {
  std::string path = ::testing::TempDir() + "/store_" + name + ".db";
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(path + suffix);
  return path;
}

// Frames in a database's WAL file, from its size (a 32-byte header, then frames of a
// 24-byte header and a 4096-byte page): with checkpoints off it only grows.
uint64_t WalFrames(const std::string& db_path) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(db_path + "-wal", ec);
  return ec || size < 32 ? 0 : (size - 32) / (24 + 4096);
}

class StoreContract : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    if (GetParam() == "sqlite") {
      std::string name = ::testing::UnitTest::GetInstance()->current_test_info()->name();
      for (char& ch : name) ch = ch == '/' ? '_' : ch;
      path_ = FreshDbPath(name);
      store_ = *OpenSqliteStore(path_);
    } else {
      store_ = NewMemoryStore();
    }
  }
  void Reopen() {
    if (GetParam() != "sqlite") return;
    store_.reset();
    store_ = *OpenSqliteStore(path_);
  }
  std::string path_;
  std::unique_ptr<Store> store_;
};

Batch SweepWithJobs(int64_t sweep, int64_t first_job, int n) {
  Batch b;
  b.sweeps.push_back(SweepRow{sweep, "s", "s.yaml", "name: s", 0, false, 1000});
  b.jobs.resize(n);
  for (int i = 0; i < n; ++i) {
    JobRow& j = b.jobs[i];
    j.id = first_job + i;
    j.sweep_id = sweep;
    j.role = Role::kAlice;
    j.config_json = "{}";
    j.key = Cat("k", first_job + i);
    j.state = JobState::kPending;
  }
  return b;
}

TEST_P(StoreContract, AppliesAndLoadsEverything) {
  ASSERT_TRUE(store_->Apply(SweepWithJobs(1, 1, 3)).ok());
  Batch b;
  b.workers.push_back(WorkerRow{"w-1", "w", 2, 10, 20, 0});
  ASSERT_TRUE(store_->Apply(b).ok());
  Reopen();
  auto snap = *store_->Load();
  ASSERT_EQ(snap.sweeps.size(), 1u);
  EXPECT_EQ(snap.sweeps[0].yaml, "name: s");
  ASSERT_EQ(snap.jobs.size(), 3u);
  EXPECT_EQ(snap.jobs[2].key, "k3");
  ASSERT_EQ(snap.workers.size(), 1u);
  EXPECT_EQ(snap.workers[0].slots, 2);
  EXPECT_EQ(store_->MaxIds()->first, 1);
  EXPECT_EQ(store_->MaxIds()->second, 3);
}

TEST_P(StoreContract, AForgottenWorkerIsKeptWithWhenItWasForgotten) {
  Batch b;
  b.workers.push_back(WorkerRow{"w-2", "w", 1, 30, 40, 5});
  b.workers.push_back(WorkerRow{"w-1", "w", 2, 10, 20, 0});
  ASSERT_TRUE(store_->Apply(b).ok());
  Batch forget;
  forget.workers.push_back(WorkerRow{"w-1", "w", 2, 10, 25, 3, 9000});
  ASSERT_TRUE(store_->Apply(forget).ok());
  Reopen();
  const auto listed = store_->GetWorkers(100);
  ASSERT_TRUE(listed.ok());
  const std::vector<WorkerRow>& workers = listed->rows;
  ASSERT_EQ(workers.size(), 2u);
  EXPECT_EQ(workers[0].id, "w-1");  // registration order
  EXPECT_EQ(workers[0].last_seen_ms, 25);
  EXPECT_EQ(workers[0].completed, 3);
  EXPECT_EQ(workers[0].forgotten_ms, 9000);
  EXPECT_EQ(workers[1].forgotten_ms, 0);
  EXPECT_EQ(listed->forgotten_left_out, 0);
  // The snapshot leaves the forgotten one out but counts its number, so that a restarted
  // coordinator neither holds the rows of every worker ever registered nor hands it out.
  Batch later;
  later.workers.push_back(WorkerRow{"w-7", "w", 1, 50, 60, 0, 9500});
  later.workers.push_back(WorkerRow{"odd-name-x", "odd-name-x", 1, 55, 60, 0});
  ASSERT_TRUE(store_->Apply(later).ok());
  const auto snap = store_->Load();
  ASSERT_TRUE(snap.ok());
  ASSERT_EQ(snap->workers.size(), 2u);
  EXPECT_EQ(snap->workers[0].id, "w-2");
  EXPECT_EQ(snap->workers[1].id, "odd-name-x");
  EXPECT_EQ(snap->max_worker_number, 7);
}

// A listing of forgotten workers is bounded: every tracked worker, and the most recently
// registered forgotten ones up to the limit, with the count of those left out.
TEST_P(StoreContract, WorkersListTheTrackedOnesAndTheLatestForgottenOnes) {
  Batch b;
  for (int i = 1; i <= 6; ++i) {
    // w-1..w-6 registered at 10..60; w-2, w-3, w-5 and w-6 forgotten.
    const bool forgotten = i != 1 && i != 4;
    b.workers.push_back(WorkerRow{Cat("w-", i), "w", 1, 10 * i, 10 * i + 5, 0, forgotten ? 1000 : 0});
  }
  ASSERT_TRUE(store_->Apply(b).ok());
  auto ids = [&](size_t limit, int64_t* left_out) {
    std::vector<std::string> out;
    const auto listed = store_->GetWorkers(limit);
    EXPECT_TRUE(listed.ok()) << listed.status();
    if (!listed.ok()) return out;
    for (const auto& w : listed->rows) out.push_back(w.id);
    *left_out = listed->forgotten_left_out;
    return out;
  };
  int64_t left_out = -1;
  EXPECT_EQ(ids(2, &left_out), (std::vector<std::string>{"w-1", "w-4", "w-5", "w-6"}));
  EXPECT_EQ(left_out, 2);
  EXPECT_EQ(ids(0, &left_out), (std::vector<std::string>{"w-1", "w-4"}));
  EXPECT_EQ(left_out, 4);
  EXPECT_EQ(ids(10, &left_out), (std::vector<std::string>{"w-1", "w-2", "w-3", "w-4", "w-5", "w-6"}));
  EXPECT_EQ(left_out, 0);
}

TEST(WorkerNumber, IsTheNumberAfterTheLastDash) {
  EXPECT_EQ(WorkerNumber("gpu-box-12"), 12);
  EXPECT_EQ(WorkerNumber("worker-1"), 1);
  EXPECT_EQ(WorkerNumber("no-number-x"), 0);
  EXPECT_EQ(WorkerNumber("nodash"), 0);
  EXPECT_EQ(WorkerNumber("trailing-"), 0);
  EXPECT_EQ(WorkerNumber("w-1234567890123456789"), 0);  // more digits than an id has
}

TEST_P(StoreContract, JobUpdatesReplaceStateButNotConfig) {
  ASSERT_TRUE(store_->Apply(SweepWithJobs(1, 1, 1)).ok());
  Batch b;
  JobRow j = store_->Load()->jobs[0];
  j.state = JobState::kLeased;
  j.lease_id = 7;
  j.worker = "w-1";
  j.config_json = "{\"changed\": true}";
  b.jobs.push_back(j);
  ASSERT_TRUE(store_->Apply(b).ok());
  Reopen();
  const JobRow got = store_->Load()->jobs[0];
  EXPECT_EQ(got.state, JobState::kLeased);
  EXPECT_EQ(got.lease_id, 7);
  EXPECT_EQ(got.worker, "w-1");
  EXPECT_EQ(got.config_json, "");  // Load leaves documents in the store
  EXPECT_EQ(*store_->GetJobConfig(1), "{}");
  EXPECT_EQ(store_->GetSweepJobConfigs(1, 1, 1)->at(1), "{}");
  EXPECT_EQ(store_->GetJobConfig(99).status().code(), absl::StatusCode::kNotFound);
}

TEST_P(StoreContract, AJobsNewKeyIsStored) {
  // A Bob's key is known only once her Alice's policy is: the job row changes its key.
  ASSERT_TRUE(store_->Apply(SweepWithJobs(1, 1, 2)).ok());
  Batch b;
  JobRow j = store_->Load()->jobs[1];  // the row inserted last
  j.key = "bob-key";
  j.state = JobState::kLeased;
  b.jobs.push_back(j);
  ASSERT_TRUE(store_->Apply(b).ok());
  Reopen();
  auto jobs = store_->Load()->jobs;
  EXPECT_EQ(jobs[0].key, "k1");
  EXPECT_EQ(jobs[1].key, "bob-key");
  EXPECT_EQ(jobs[1].state, JobState::kLeased);
  // A row inserted earlier, and a row inserted and changed in one batch.
  Batch c;
  jobs[0].key = "first-key";
  c.jobs.push_back(jobs[0]);
  Batch more = SweepWithJobs(1, 3, 1);
  more.jobs[0].key = "fresh-key";
  c.jobs.push_back(more.jobs[0]);
  more.jobs[0].key = "fresh-key-2";
  c.jobs.push_back(more.jobs[0]);
  ASSERT_TRUE(store_->Apply(c).ok());
  Reopen();
  jobs = store_->Load()->jobs;
  ASSERT_EQ(jobs.size(), 3u);
  EXPECT_EQ(jobs[0].key, "first-key");
  EXPECT_EQ(jobs[2].key, "fresh-key-2");
}

TEST_P(StoreContract, ResultsAreInsertedOnce) {
  ASSERT_TRUE(store_->Apply(SweepWithJobs(1, 1, 1)).ok());
  Batch b;
  b.policies.emplace_back("p1", "{\"pi\": []}");
  b.results.push_back(ResultRow{"k1", "d1", {{"m", 1.5}}, "{}", "p1", 5});
  ASSERT_TRUE(store_->Apply(b).ok());
  Batch again;
  again.results.push_back(ResultRow{"k1", "d2", {{"m", 9.0}}, "{}", "", 6});  // a retried completion
  ASSERT_TRUE(store_->Apply(again).ok());
  Reopen();
  auto r = *store_->GetResult("k1");
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->digest, "d1");
  EXPECT_EQ(r->metrics.at("m"), 1.5);
  EXPECT_EQ(r->policy_digest, "p1");
  EXPECT_EQ(**store_->GetPolicy("p1"), "{\"pi\": []}");
  EXPECT_FALSE(store_->GetResult("nope")->has_value());
  EXPECT_TRUE(*store_->HasResult("k1"));
  EXPECT_FALSE(*store_->HasResult("nope"));
  EXPECT_FALSE(store_->GetPolicy("nope")->has_value());
}

TEST_P(StoreContract, ManyKeysAndDocumentsAreReadAtOnceInOrder) {
  Batch jobs = SweepWithJobs(1, 1, 3);
  for (auto& j : jobs.jobs) j.config_json = "{\"job\": " + std::to_string(j.id) + "}";
  ASSERT_TRUE(store_->Apply(jobs).ok());
  Batch b;
  b.results.push_back(ResultRow{"k1", "d1", {}, "{}", "", 5});
  b.results.push_back(ResultRow{"k3", "d3", {}, "{}", "", 5});
  ASSERT_TRUE(store_->Apply(b).ok());
  Reopen();
  auto has = store_->HasResults({"k3", "nope", "k1", "k1"});
  ASSERT_TRUE(has.ok()) << has.status();
  EXPECT_EQ(*has, (std::vector<bool>{true, false, true, true}));
  EXPECT_TRUE(store_->HasResults({})->empty());
  auto docs = store_->GetJobConfigs({3, 1});
  ASSERT_TRUE(docs.ok()) << docs.status();
  EXPECT_EQ(*docs, (std::vector<std::string>{"{\"job\": 3}", "{\"job\": 1}"}));
  EXPECT_EQ(store_->GetJobConfigs({1, 99}).status().code(), absl::StatusCode::kNotFound);
  // A failed read leaves the store usable: nothing is left open.
  ASSERT_TRUE(store_->Apply(SweepWithJobs(2, 4, 1)).ok());
  EXPECT_TRUE(*store_->HasResult("k1"));
}

TEST_P(StoreContract, SweepMetricsComeByResultKeyForThatSweepOnly) {
  ASSERT_TRUE(store_->Apply(SweepWithJobs(1, 1, 3)).ok());
  ASSERT_TRUE(store_->Apply(SweepWithJobs(2, 4, 1)).ok());
  Batch b;
  b.results.push_back(ResultRow{"k1", "d1", {{"a", 1.0}, {"b", 2.0}}, "{}", "", 5});
  b.results.push_back(ResultRow{"k3", "d3", {{"a", 3.0}}, "{}", "", 5});
  b.results.push_back(ResultRow{"k4", "d4", {{"a", 4.0}}, "{}", "", 5});  // sweep 2's
  ASSERT_TRUE(store_->Apply(b).ok());
  Reopen();
  auto m = store_->GetSweepMetrics(1, 1, 1000);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->size(), 2u);  // k2 has no result, k4 is another sweep's
  EXPECT_EQ(m->at("k1"), (std::map<std::string, double>{{"a", 1.0}, {"b", 2.0}}));
  EXPECT_EQ(m->at("k3").at("a"), 3.0);
  EXPECT_TRUE(store_->GetSweepMetrics(7, 1, 1000)->empty());
  // A page of the sweep's jobs: ids 2 and 3 only.
  auto page = store_->GetSweepMetrics(1, 2, 3);
  ASSERT_TRUE(page.ok()) << page.status();
  ASSERT_EQ(page->size(), 1u);
  EXPECT_EQ(page->count("k3"), 1u);
  EXPECT_EQ(store_->GetSweepJobConfigs(1, 2, 3)->size(), 2u);
  EXPECT_EQ(store_->GetSweepJobConfigs(1, 1, 1000)->size(), 3u);
}

TEST_P(StoreContract, BatchIsAtomic) {
  ASSERT_TRUE(store_->Apply(SweepWithJobs(1, 1, 1)).ok());
  Batch bad = SweepWithJobs(2, 10, 2);
  bad.sweeps.clear();  // jobs of a sweep that does not exist: foreign key
  bad.results.push_back(ResultRow{"k10", "d", {}, "{}", "", 1});
  EXPECT_FALSE(store_->Apply(bad).ok());
  Reopen();
  EXPECT_EQ(store_->Load()->jobs.size(), 1u);
  // (The memory fake checks only the job foreign key; SQLite rolls back the whole batch.)
  if (GetParam() == "sqlite") {
    EXPECT_FALSE(store_->GetResult("k10")->has_value());
  }
}

INSTANTIATE_TEST_SUITE_P(Stores, StoreContract, ::testing::Values("sqlite", "memory"),
                         [](const auto& param_info) { return param_info.param; });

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
  EXPECT_EQ(Column(db, "PRAGMA user_version"), std::vector<std::string>{"4"});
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
  { ASSERT_TRUE(OpenSqliteStore(old).ok()); }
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
  EXPECT_EQ(Column(db, "PRAGMA user_version"), std::vector<std::string>{"4"});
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
