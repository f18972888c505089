#include "server/sqlite_checkpointer.h"

#include <utility>

#include "common/base/process.h"

namespace tells {
namespace {

constexpr absl::Duration kQuiet = absl::Milliseconds(100);
constexpr absl::Duration kEvery = absl::Seconds(1);

}  // namespace

std::unique_ptr<Checkpointer> Checkpointer::Start(const std::string& path, sqlite3* writer,
                                                  absl::Mutex* writer_mu) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX, nullptr) != SQLITE_OK) {
    sqlite3_close_v2(db);
    return nullptr;
  }
  sqlite3_busy_timeout(db, 1000);
  // A connection checkpoints only once it has read the database and so knows it is in
  // WAL mode; until then sqlite3_wal_checkpoint_v2 succeeds and does nothing.
  if (sqlite3_exec(db, "PRAGMA journal_mode", nullptr, nullptr, nullptr) != SQLITE_OK) {
    sqlite3_close_v2(db);
    return nullptr;
  }
  {
    absl::MutexLock lock(writer_mu);
    sqlite3_wal_autocheckpoint(writer, 0);
  }
  std::unique_ptr<Checkpointer> c(new Checkpointer(db, writer, writer_mu));
  c->thread_ = std::thread([p = c.get()] { p->Loop(); });
  return c;
}

Checkpointer::~Checkpointer() {
  {
    absl::MutexLock lock(&mu_);
    stop_ = true;
  }
  if (thread_.joinable()) thread_.join();
  sqlite3_close_v2(db_);
}

void Checkpointer::Committed() {
  absl::MutexLock lock(&mu_);
  ++commits_;
}

void Checkpointer::Soon(bool idle) {
  absl::MutexLock lock(&mu_);
  soon_ = true;
  truncate_ = truncate_ || idle;
}

void Checkpointer::Loop() {
  NameThisThread("tells-ckpt");
  absl::MutexLock lock(&mu_);
  while (true) {
    mu_.Await(absl::Condition(
        +[](Checkpointer* c)
             ABSL_EXCLUSIVE_LOCKS_REQUIRED(c->mu_) { return c->stop_ || c->commits_ > c->checkpointed_; },
        this));
    // Wait for a pause in the writes, for at most kEvery, or until asked.
    const absl::Time first = absl::Now();
    while (!stop_ && !soon_) {
      const int64_t seen = commits_;
      mu_.AwaitWithTimeout(
          absl::Condition(
              +[](Checkpointer* c) ABSL_EXCLUSIVE_LOCKS_REQUIRED(c->mu_) { return c->stop_ || c->soon_; },
              this),
          kQuiet);
      if (commits_ == seen || absl::Now() - first >= kEvery) break;
    }
    if (stop_) return;
    soon_ = false;
    const bool truncate = std::exchange(truncate_, false);
    checkpointed_ = commits_;
    mu_.Unlock();
    const bool working = Checkpoint(truncate);
    mu_.Lock();
    if (!working) {
      absl::MutexLock writes(writer_mu_);
      sqlite3_wal_autocheckpoint(writer_, 1000);  // the writer checkpoints again, as by default
      return;
    }
  }
}

bool Checkpointer::Checkpoint(bool truncate) {
  int wal_frames = 0, copied = 0;
  int rc = SQLITE_BUSY;
  if (truncate) {
    // Nothing is left to run: one checkpoint copies the rest, holding writers off (none
    // are expected), and truncates the WAL's file. Not under the writer's mutex: clients
    // reading their results go on. If a writer keeps it out, the passes below follow.
    rc = sqlite3_wal_checkpoint_v2(db_, nullptr, SQLITE_CHECKPOINT_TRUNCATE, &wal_frames, &copied);
  }
  if (rc == SQLITE_BUSY) {
    rc = sqlite3_wal_checkpoint_v2(db_, nullptr, SQLITE_CHECKPOINT_PASSIVE, &wal_frames, &copied);
    if (rc == SQLITE_OK && wal_frames >= 0) {
      absl::MutexLock writes(writer_mu_);
      rc = sqlite3_wal_checkpoint_v2(db_, nullptr, SQLITE_CHECKPOINT_PASSIVE, &wal_frames, &copied);
    }
  }
  return rc == SQLITE_OK && wal_frames >= 0;  // -1 frames: not in WAL mode after all
}

}  // namespace tells
