// The results database's schema: its version in PRAGMA user_version, and the migrations
// that take a file written by an earlier coordinator to the present one.
//
// Tables (docs/architecture.md, "Database"): sweeps, jobs (config_json, key, state 1-6 as
// store.h's JobState, lease and attempts), workers, results (one per job key: digest,
// curves as a serialized tells.v1.Curves, policy_digest), metrics (result, name, value)
// and policies (digest, a serialized tells.v1.Policy).
#pragma once

#include <sqlite3.h>

#include <string>

#include "absl/status/status.h"

namespace tells {

// Brings the open database to the current schema: a new file gets it in one step, an
// older one is migrated version by version, each step in one transaction. A file from a
// newer coordinator is refused (FailedPrecondition). Errors name `path`.
absl::Status MigrateSchema(sqlite3* db, const std::string& path);

// Tests only: the SQL that takes a database from schema version `version - 1` to
// `version` (1: the first schema), to make files as earlier coordinators wrote them.
// Versions 1 to 3 are SQL alone.
std::string SqliteMigrationForTest(int version);

}  // namespace tells
