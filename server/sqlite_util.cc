#include "server/sqlite_util.h"

#include "common/base/strings.h"

namespace tells {

std::string ColumnText(sqlite3_stmt* s, int col) {
  const auto* p = static_cast<const char*>(sqlite3_column_blob(s, col));
  return p ? std::string(p, static_cast<size_t>(sqlite3_column_bytes(s, col))) : std::string();
}

void BindText(sqlite3_stmt* s, int i, const std::string& v) {
  sqlite3_bind_text(s, i, v.data(), static_cast<int>(v.size()), SQLITE_STATIC);
}

void BindBlob(sqlite3_stmt* s, int i, const std::string& v) {
  sqlite3_bind_blob(s, i, v.data(), static_cast<int>(v.size()), SQLITE_STATIC);
}

absl::Status SqliteError(sqlite3* db, const char* what) {
  const int code = sqlite3_errcode(db) & 0xff;
  const std::string msg = Cat("sqlite: ", what, ": ", sqlite3_errmsg(db));
  if (code == SQLITE_FULL) return absl::ResourceExhaustedError(msg);
  if (code == SQLITE_CORRUPT || code == SQLITE_NOTADB) return absl::DataLossError(msg);
  if (code == SQLITE_BUSY || code == SQLITE_IOERR) return absl::UnavailableError(msg);
  return absl::InternalError(msg);
}

absl::Status SqliteExec(sqlite3* db, const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string msg = err ? err : "unknown error";
    sqlite3_free(err);
    const int code = sqlite3_errcode(db) & 0xff;
    if (code == SQLITE_FULL) return absl::ResourceExhaustedError(Cat("sqlite: ", msg));
    if (code == SQLITE_CORRUPT || code == SQLITE_NOTADB) return absl::DataLossError(Cat("sqlite: ", msg));
    return absl::InternalError(Cat("sqlite: ", msg));
  }
  return absl::OkStatus();
}

}  // namespace tells
