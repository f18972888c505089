// Folds the results database's WAL into the database file on a connection and thread of
// its own, so that no write waits for a checkpoint's copying and fsync.
//
// Passive checkpoints copy what readers no longer need and never block the writer. One
// runs once writes pause for 100 ms, or a second after the first commit it would cover
// while they go on: so the WAL is already copied when a sweep's last result is in, and
// closing the database has little left to do. The WAL restarts from its beginning only
// when a write begins with every frame copied, which under steady writes never happens
// by itself, so the last few frames are copied with writes held (the writer's mutex).
// When no work is left (Soon(true)) the checkpoint truncates the WAL file too.
//
// Thread-safety: Committed and Soon may be called from any thread.
#pragma once

#include <sqlite3.h>

#include <memory>
#include <string>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace tells {

class Checkpointer {
 public:
  // Opens a second connection to `path`. `writer` is the writing connection, every use of
  // which holds `*writer_mu`; its automatic checkpoints are turned off while this one
  // runs. Returns nullptr (and the writer keeps SQLite's automatic checkpoints) if the
  // second connection cannot be opened.
  static std::unique_ptr<Checkpointer> Start(const std::string& path, sqlite3* writer,
                                             absl::Mutex* writer_mu);
  ~Checkpointer();  // stops the thread and closes its connection
  Checkpointer(const Checkpointer&) = delete;
  Checkpointer& operator=(const Checkpointer&) = delete;

  // A write transaction committed.
  void Committed();
  // Writes have stopped for a while: checkpoint now. `idle`: no work is left at all, and
  // the WAL's file is cut back to nothing too (so that closing the database, which
  // deletes it, has no blocks left to free).
  void Soon(bool idle);

 private:
  Checkpointer(sqlite3* db, sqlite3* writer, absl::Mutex* writer_mu)
      : db_(db), writer_(writer), writer_mu_(writer_mu) {}
  void Loop();
  // One checkpoint; false if checkpoints no longer work here (then the writer's own resume).
  bool Checkpoint(bool truncate);

  sqlite3* const db_;  // used by the thread alone
  sqlite3* const writer_ ABSL_PT_GUARDED_BY(writer_mu_);
  absl::Mutex* const writer_mu_;
  absl::Mutex mu_;
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  bool soon_ ABSL_GUARDED_BY(mu_) = false;      // Soon was called
  bool truncate_ ABSL_GUARDED_BY(mu_) = false;  // ... with idle
  int64_t commits_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t checkpointed_ ABSL_GUARDED_BY(mu_) = 0;  // commits_ when the last checkpoint started
  std::thread thread_;
};

}  // namespace tells
