// The coordinator's persistent state behind an interface (after the pattern of Ray's store client).
//
// SqliteStore (sqlite_store.cc) is the real one; MemoryStore (memory_store.cc) is the
// fake for scheduler unit tests. One contract suite (tests/unit/store_test.cc) runs on both.
//
// Every change goes through Apply(batch), which is atomic: either all of a batch is
// stored or none of it (a full disk fails the whole batch and leaves the file as it was).
// Results are content-addressed by job key and policies by digest; putting one that is
// already there is a no-op, so a retried completion is recorded exactly once.
//
// Thread-safety: implementations are safe to call from several threads; the scheduler
// calls them under its own lock anyway.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/game/role.h"

namespace tells {

enum class JobState : int { kBlocked = 1, kPending = 2, kLeased = 3, kDone = 4, kFailed = 5, kCancelled = 6 };
const char* JobStateName(JobState s);
inline bool IsTerminal(JobState s) {
  return s == JobState::kDone || s == JobState::kFailed || s == JobState::kCancelled;
}

struct SweepRow {
  int64_t id = 0;
  std::string name;
  std::string source;  // file name it was submitted as
  std::string yaml;    // the sweep file's text, as submitted
  int32_t priority = 0;
  bool cancelled = false;
  int64_t created_ms = 0;
  std::string owner;       // the NAME of the token that submitted it (empty without auth)
  std::string request_id;  // the client's, for a retried submit; may be empty
};

struct JobRow {
  int64_t id = 0;
  int64_t sweep_id = 0;
  Role role = Role::kAlice;
  int64_t alice_job = 0;    // Bob only
  std::string config_json;  // job document without the Alice policy
  std::string key;          // empty for a Bob until its Alice is done
  JobState state = JobState::kPending;
  int32_t attempts = 0;  // failed runs (expired leases do not count)
  int64_t lease_id = 0;
  std::string worker;
  int64_t lease_expiry_ms = 0;
  bool reused = false;  // satisfied from the result cache
  std::string error;
  int64_t updated_ms = 0;
  bool verified = false;  // a second run on another worker gave the same digest
};

struct ResultRow {
  std::string key;
  std::string digest;  // the result's digest (common/job/result.h)
  std::map<std::string, double> metrics;
  std::string curves;         // a serialized tells.v1.Curves
  std::string policy_digest;  // Alice only
  int64_t created_ms = 0;
};

struct WorkerRow {
  std::string id;
  std::string name;
  int32_t slots = 0;
  int64_t registered_ms = 0;
  int64_t last_seen_ms = 0;
  int64_t completed = 0;
  int64_t forgotten_ms = 0;    // when the coordinator stopped tracking it (0: it tracks it)
  std::string secret_sha256;   // of the secret its registration was given
  int64_t quarantined_ms = 0;  // when two runs contradicted its result (0: it is not); leased nothing
  std::string quarantine_reason;
};

// One atomic change.
struct Batch {
  std::vector<SweepRow> sweeps;    // upserted by id
  std::vector<JobRow> jobs;        // upserted by id
  std::vector<ResultRow> results;  // inserted unless the key exists
  std::vector<std::pair<std::string, std::string>>
      policies;                    // digest, serialized tells.v1.Policy; inserted unless present
  std::vector<WorkerRow> workers;  // upserted by id
  bool empty() const {
    return sweeps.empty() && jobs.empty() && results.empty() && policies.empty() && workers.empty();
  }
};

struct Snapshot {
  std::vector<SweepRow> sweeps;
  std::vector<JobRow> jobs;        // config_json left empty: GetJobConfig reads it
  std::vector<WorkerRow> workers;  // the tracked ones (forgotten_ms 0), in registration order
  // The highest WorkerNumber of every worker row, forgotten ones included, so that a
  // restarted coordinator never hands a number out again without reading those rows.
  int64_t max_worker_number = 0;
};

struct WorkerRows {
  std::vector<WorkerRow> rows;
  int64_t forgotten_left_out = 0;  // forgotten workers registered earlier than those in rows
};

// The number a worker id ends with ("name-12": 12), as the scheduler gives them; 0 for
// an id without one.
inline int64_t WorkerNumber(std::string_view id) {
  const auto dash = id.rfind('-');
  if (dash == std::string_view::npos || dash + 1 >= id.size() || id.size() - dash > 19) return 0;
  int64_t n = 0;
  for (const char c : id.substr(dash + 1)) {
    if (c < '0' || c > '9') return 0;
    n = 10 * n + (c - '0');
  }
  return n;
}

class Store {
 public:
  virtual ~Store() = default;

  virtual absl::Status Apply(const Batch& batch) = 0;
  // Everything the scheduler needs to rebuild its state after a restart.
  virtual absl::StatusOr<Snapshot> Load() = 0;
  virtual absl::StatusOr<std::optional<ResultRow>> GetResult(const std::string& key) = 0;
  // Whether a result is stored, without reading it (the reuse check on every submit).
  virtual absl::StatusOr<bool> HasResult(const std::string& key) = 0;
  // The same for many keys at once (a whole sweep's): one answer per key, in order.
  virtual absl::StatusOr<std::vector<bool>> HasResults(const std::vector<std::string>& keys) {
    return ReadEach<bool>(keys, [&](const std::string& k) { return HasResult(k); });
  }
  // Job documents are kept out of the scheduler's memory and read when needed.
  virtual absl::StatusOr<std::string> GetJobConfig(int64_t job_id) = 0;
  // The documents of several jobs at once (a lease's): one per id, in order.
  virtual absl::StatusOr<std::vector<std::string>> GetJobConfigs(const std::vector<int64_t>& job_ids) {
    return ReadEach<std::string>(job_ids, [&](int64_t id) { return GetJobConfig(id); });
  }
  // The documents of a sweep's jobs with ids in [first_id, last_id] (a page of them).
  virtual absl::StatusOr<std::map<int64_t, std::string>> GetSweepJobConfigs(int64_t sweep_id,
                                                                            int64_t first_id,
                                                                            int64_t last_id) = 0;
  // The metrics of every stored result of a sweep's jobs with ids in [first_id, last_id],
  // by result key, without reading the results' curves (what `tells results` needs).
  virtual absl::StatusOr<std::map<std::string, std::map<std::string, double>>> GetSweepMetrics(
      int64_t sweep_id, int64_t first_id, int64_t last_id) = 0;
  // A serialized tells.v1.Policy.
  virtual absl::StatusOr<std::optional<std::string>> GetPolicy(const std::string& digest) = 0;
  // Every tracked worker and the `forgotten_limit` most recently registered forgotten
  // ones, in registration order (those of the same millisecond by id).
  virtual absl::StatusOr<WorkerRows> GetWorkers(size_t forgotten_limit) = 0;
  // Largest ids in use (0 when empty), so that new ids never collide after a restart.
  virtual absl::StatusOr<std::pair<int64_t, int64_t>> MaxIds() = 0;  // sweeps, jobs
  // A consistent copy of the whole database into `path` (SQLite's online backup).
  virtual absl::Status Backup(const std::string& path) = 0;
  // A hint that writes have stopped for a while: fold the journal into the database now.
  // `idle`: no work is left at all, and the journal's file is cut back to nothing too (so
  // that closing the database, which deletes it, has no blocks left to free).
  virtual void CheckpointSoon(bool /*idle*/) {}
  // Pages written out before their transaction committed because the page cache was full
  // (SQLite's SQLITE_DBSTATUS_CACHE_SPILL), for the coordinator's log; 0 for the fake.
  virtual int64_t CacheSpills() { return 0; }

 protected:
  // One read per item, in order; the first failure is the answer (the many-item reads).
  template <class T, class Item, class Read>
  static absl::StatusOr<std::vector<T>> ReadEach(const std::vector<Item>& items, Read read) {
    std::vector<T> out;
    out.reserve(items.size());
    for (const auto& item : items) {
      auto one = read(item);
      if (!one.ok()) return one.status();
      out.push_back(*std::move(one));
    }
    return out;
  }
};

struct SqliteOptions {
  // The writing connection's page cache, in MB; 0: SQLite's default (~2 MB). A transaction
  // that dirties more pages than it holds (a big submit into a big file) spills them to the
  // WAL before it commits and writes them again at the commit.
  int cache_mb = 0;
  // False: the WAL is never folded into the database file, so that it only grows (tests
  // count the frames a write adds from its size).
  bool checkpoints = true;
};

// Opens (creating or migrating) the SQLite database at `path` (sqlite_store.h).
absl::StatusOr<std::unique_ptr<Store>> OpenSqliteStore(const std::string& path,
                                                       const SqliteOptions& options = {});
std::unique_ptr<Store> NewMemoryStore();

}  // namespace tells
