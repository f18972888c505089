// Small RAII helpers over SQLite's C API, shared by the store, its schema migrations and
// its checkpointer.
#pragma once

#include <sqlite3.h>

#include <string>

#include "absl/status/status.h"

namespace tells {

// A prepared statement, finalized when it goes.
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

// A text or blob column's bytes.
std::string ColumnText(sqlite3_stmt* s, int col);
void BindText(sqlite3_stmt* s, int i, const std::string& v);  // without copying
void BindBlob(sqlite3_stmt* s, int i, const std::string& v);

// The connection's last error as a status: ResourceExhausted for a full disk,
// Unavailable for a busy or failing file, Internal otherwise.
absl::Status SqliteError(sqlite3* db, const char* what);
// Runs SQL (several statements, no results).
absl::Status SqliteExec(sqlite3* db, const char* sql);

}  // namespace tells
