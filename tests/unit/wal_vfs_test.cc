// The WAL-gathering VFS (server/wal_vfs.h): commits reach the file before SQLite returns
// from them, in few writes; checkpoints read ahead; what it writes is a whole database
// for SQLite's own VFS; and a process killed while committing loses no commit it made.
#include "server/wal_vfs.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <string>

namespace tells {
namespace {

std::string FreshPath(const std::string& name) {
  const std::string path = ::testing::TempDir() + "/wal_vfs_" + name + ".db";
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(path + suffix);
  return path;
}

sqlite3* Open(const std::string& path, const char* vfs) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, vfs), SQLITE_OK);
  return db;
}

void Exec(sqlite3* db, const std::string& sql) {
  char* error = nullptr;
  ASSERT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error), SQLITE_OK) << sql << ": " << error;
}

int64_t Query(sqlite3* db, const std::string& sql) {
  sqlite3_stmt* s = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &s, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
  int64_t v = -1;
  if (sqlite3_step(s) == SQLITE_ROW) v = sqlite3_column_int64(s, 0);
  sqlite3_finalize(s);
  return v;
}

std::string QueryText(sqlite3* db, const std::string& sql) {
  sqlite3_stmt* s = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &s, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
  std::string v;
  if (sqlite3_step(s) == SQLITE_ROW) v = reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
  sqlite3_finalize(s);
  return v;
}

sqlite3* OpenWal(const std::string& path) {
  sqlite3* db = Open(path, WalVfsName());
  Exec(db, "PRAGMA journal_mode=WAL");
  Exec(db, "PRAGMA synchronous=NORMAL");
  sqlite3_wal_autocheckpoint(db, 0);  // checkpoints only when a test asks
  return db;
}

// A passive checkpoint on `db`, and what the VFS counted while it ran.
struct Checkpointed {
  int rc = SQLITE_ERROR;
  int frames = 0;  // in the WAL
  int copied = 0;  // of them, into the database file
  WalVfsStats before, after;
  uint64_t db_writes() const { return after.db_writes - before.db_writes; }
  uint64_t db_write_calls() const { return after.db_write_calls - before.db_write_calls; }
};
Checkpointed Checkpoint(sqlite3* db) {
  Checkpointed c;
  c.before = GetWalVfsStats();
  c.rc = sqlite3_wal_checkpoint_v2(db, nullptr, SQLITE_CHECKPOINT_PASSIVE, &c.frames, &c.copied);
  c.after = GetWalVfsStats();
  return c;
}

TEST(WalVfs, EachCommitIsWrittenInOneGoBeforeSqliteReturnsFromIt) {
  const std::string path = FreshPath("commit");
  sqlite3* db = OpenWal(path);
  Exec(db, "CREATE TABLE t(id INTEGER PRIMARY KEY, doc BLOB)");
  sqlite3* other = Open(path, nullptr);  // SQLite's own VFS, its own file descriptors
  for (int i = 1; i <= 20; ++i) {
    const WalVfsStats before = GetWalVfsStats();
    // ~27 KB, like a result: a leaf and six overflow pages of 4 KB, each its own frame.
    Exec(db, "INSERT INTO t VALUES(" + std::to_string(i) + ", randomblob(27000))");
    const WalVfsStats after = GetWalVfsStats();
    EXPECT_EQ(after.commit_flushes - before.commit_flushes, 1u) << "commit " << i;
    EXPECT_EQ(after.late_flushes, before.late_flushes) << "commit " << i << " was not recognised";
    EXPECT_EQ(after.buffered_bytes, 0u);
    EXPECT_GE(after.wal_writes - before.wal_writes, 14u);  // two per frame, as SQLite asks
    EXPECT_LE(after.wal_write_calls - before.wal_write_calls, 2u);
    // Another connection sees the commit as soon as SQLite returned from it.
    EXPECT_EQ(Query(other, "SELECT count(*) FROM t"), i);
  }
  sqlite3_close(other);
  sqlite3_close(db);
}

TEST(WalVfs, ATransactionLargerThanOneWriteIsWrittenWhole) {
  // The platform's VFS takes at most 128 KiB a call; a 3 MB transaction goes in pieces.
  const std::string path = FreshPath("large");
  sqlite3* db = OpenWal(path);
  Exec(db, "CREATE TABLE t(id INTEGER PRIMARY KEY, doc BLOB)");
  Exec(db,
       "WITH RECURSIVE c(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM c WHERE i < 3000) "
       "INSERT INTO t SELECT i, zeroblob(1000) FROM c");
  sqlite3* other = Open(path, nullptr);
  EXPECT_EQ(Query(other, "SELECT count(*) FROM t"), 3000);
  EXPECT_EQ(Query(other, "SELECT sum(length(doc)) FROM t"), 3000000);
  sqlite3_close(other);
  sqlite3_close(db);
}

TEST(WalVfs, ACheckpointReadsAheadAndLeavesAWholeDatabase) {
  const std::string path = FreshPath("checkpoint");
  sqlite3* db = OpenWal(path);
  Exec(db, "CREATE TABLE t(id INTEGER PRIMARY KEY, doc BLOB)");
  for (int i = 1; i <= 100; ++i) {
    Exec(db, "INSERT INTO t VALUES(" + std::to_string(i) + ", randomblob(27000))");
  }
  const std::string digest =
      QueryText(db, "SELECT group_concat(hex(substr(doc, 1, 8)) || length(doc)) FROM t");
  sqlite3* checkpointer = OpenWal(path);
  Exec(checkpointer, "SELECT count(*) FROM t");  // knows the file is in WAL mode
  const Checkpointed c = Checkpoint(checkpointer);
  ASSERT_EQ(c.rc, SQLITE_OK);
  EXPECT_EQ(c.copied, c.frames);
  EXPECT_GT(c.frames, 700);
  const uint64_t reads = c.after.wal_reads - c.before.wal_reads;
  const uint64_t calls = c.after.wal_read_calls - c.before.wal_read_calls;
  EXPECT_GE(reads, static_cast<uint64_t>(c.frames) / 2);
  EXPECT_LT(calls, reads / 4) << calls << " reads of the WAL for " << reads << " pages";
  sqlite3_close(checkpointer);
  sqlite3_close(db);
  // SQLite's own VFS finds every row as written.
  sqlite3* plain = Open(path, nullptr);
  EXPECT_EQ(QueryText(plain, "PRAGMA integrity_check"), "ok");
  EXPECT_EQ(QueryText(plain, "SELECT group_concat(hex(substr(doc, 1, 8)) || length(doc)) FROM t"), digest);
  sqlite3_close(plain);
}

// What the database file alone holds (no WAL): a copy of it opened with SQLite's own VFS.
std::string FileAlone(const std::string& path, const std::string& sql) {
  const std::string copy = path + ".alone";
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(copy + suffix);
  std::filesystem::copy_file(path, copy);
  sqlite3* plain = Open(copy, nullptr);
  std::string out = QueryText(plain, "PRAGMA integrity_check") + " " + QueryText(plain, sql);
  sqlite3_close(plain);
  return out;
}

const char* const kDigest = "SELECT group_concat(hex(substr(doc, 1, 8)) || length(doc)) FROM t";

// A table of `rows` documents of 27 KB committed one by one, and a second connection
// that knows the file is in WAL mode, to checkpoint with.
sqlite3* FillAndOpenCheckpointer(const std::string& path, sqlite3** db, int rows) {
  *db = OpenWal(path);
  Exec(*db, "CREATE TABLE t(id INTEGER PRIMARY KEY, doc BLOB)");
  for (int i = 1; i <= rows; ++i) Exec(*db, "INSERT INTO t(doc) VALUES(randomblob(27000))");
  sqlite3* checkpointer = OpenWal(path);
  Exec(checkpointer, "SELECT count(*) FROM t");
  return checkpointer;
}

TEST(WalVfs, ACheckpointWritesRunsOfAdjacentPagesTogether) {
  const std::string path = FreshPath("gathered");
  sqlite3* db = nullptr;
  sqlite3* checkpointer = FillAndOpenCheckpointer(path, &db, 100);
  const std::string digest = QueryText(db, kDigest);
  const Checkpointed c = Checkpoint(checkpointer);
  ASSERT_EQ(c.rc, SQLITE_OK);
  EXPECT_EQ(c.copied, c.frames);
  EXPECT_GT(c.db_writes(), 600u);
  EXPECT_LT(c.db_write_calls(), c.db_writes() / 10)
      << c.db_write_calls() << " writes to the file for " << c.db_writes() << " pages";
  EXPECT_FALSE(c.after.poisoned);
  // Every page is in the file before SQLite counts the checkpoint done.
  EXPECT_EQ(FileAlone(path, kDigest), "ok " + digest);
  sqlite3_close(checkpointer);
  sqlite3_close(db);
}

// The pages that grow the file are written once: their space is allocated, not filled
// with zeros first (which doubled what the checkpoints of a sweep wrote).
TEST(WalVfs, TheSpaceACheckpointNeedsIsAllocatedNotWritten) {
  const std::string path = FreshPath("allocated");
  {
    const std::string probe = path + ".probe";
    const int fd = ::open(probe.c_str(), O_CREAT | O_RDWR, 0600);
    ASSERT_GE(fd, 0);
    const bool can = fallocate(fd, 0, 0, 1 << 16) == 0;
    ::close(fd);
    std::filesystem::remove(probe);
    if (!can) GTEST_SKIP() << "no fallocate on " << ::testing::TempDir();
  }
  sqlite3* db = nullptr;
  sqlite3* checkpointer = FillAndOpenCheckpointer(path, &db, 100);
  const std::string digest = QueryText(db, kDigest);
  const Checkpointed c = Checkpoint(checkpointer);
  ASSERT_EQ(c.rc, SQLITE_OK);
  EXPECT_EQ(c.copied, c.frames);
  EXPECT_GT(c.after.space_allocated - c.before.space_allocated, 100u * 27000u);
  EXPECT_EQ(c.after.space_zero_filled, c.before.space_zero_filled);
  EXPECT_EQ(FileAlone(path, kDigest), "ok " + digest);
  sqlite3_close(checkpointer);
  sqlite3_close(db);
}

TEST(WalVfs, WithoutTheSpaceItNeedsACheckpointWritesPageByPage) {
  const std::string path = FreshPath("no_space");
  sqlite3* db = nullptr;
  sqlite3* checkpointer = FillAndOpenCheckpointer(path, &db, 20);
  const std::string digest = QueryText(db, kDigest);
  RefuseSpaceForTest(true);
  const Checkpointed c = Checkpoint(checkpointer);
  RefuseSpaceForTest(false);
  ASSERT_EQ(c.rc, SQLITE_OK);
  EXPECT_GT(c.db_writes(), 100u);
  EXPECT_EQ(c.db_write_calls(), c.db_writes());
  EXPECT_EQ(FileAlone(path, kDigest), "ok " + digest);
  sqlite3_close(checkpointer);
  sqlite3_close(db);
}

// The case gathering could get wrong: a partial checkpoint (a reader holds an older
// snapshot) records its pages as copied with no call after the last write that could
// fail. If that write fails, nothing may read the database again until a restart, and
// the restart finds every commit.
TEST(WalVfs, AFailedLastCheckpointWriteStopsAllReadsAndARestartLosesNothing) {
  const std::string path = FreshPath("poisoned");
  sqlite3* db = nullptr;
  sqlite3* checkpointer = FillAndOpenCheckpointer(path, &db, 20);
  sqlite3* reader = OpenWal(path);
  Exec(reader, "BEGIN");
  EXPECT_EQ(Query(reader, "SELECT count(*) FROM t"), 20);  // holds its snapshot
  for (int i = 0; i < 10; ++i) Exec(db, "INSERT INTO t(doc) VALUES(randomblob(27000))");
  const std::string digest = QueryText(db, kDigest);
  FailCheckpointEndForTest(true);
  const Checkpointed c = Checkpoint(checkpointer);  // its outcome is SQLite's to choose
  FailCheckpointEndForTest(false);
  EXPECT_GT(c.copied, 0);
  EXPECT_LT(c.copied, c.frames);  // partial: the reader's snapshot holds the rest back
  EXPECT_TRUE(c.after.poisoned);
  Exec(reader, "COMMIT");
  // A new read would take the pages the checkpoint claims from the file: it fails instead.
  sqlite3_stmt* s = nullptr;
  int rc = sqlite3_prepare_v2(db, kDigest, -1, &s, nullptr);
  if (rc == SQLITE_OK) rc = sqlite3_step(s);
  sqlite3_finalize(s);
  EXPECT_NE(rc, SQLITE_ROW);
  EXPECT_NE(rc, SQLITE_DONE);
  EXPECT_NE(sqlite3_exec(db, "INSERT INTO t(doc) VALUES(zeroblob(10))", nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(reader);
  sqlite3_close(checkpointer);
  sqlite3_close(db);
  EXPECT_TRUE(std::filesystem::exists(path + "-wal"));  // the close could not checkpoint: kept
  ClearPoisonForTest();                                 // a restart
  sqlite3* plain = Open(path, nullptr);
  EXPECT_EQ(QueryText(plain, "PRAGMA integrity_check"), "ok");
  EXPECT_EQ(Query(plain, "SELECT count(*) FROM t"), 30);
  EXPECT_EQ(QueryText(plain, kDigest), digest);
  sqlite3_close(plain);
}

TEST(WalVfs, AProcessKilledWhileCommittingLosesNoCommitItMade) {
  const std::string path = FreshPath("kill");
  {
    sqlite3* db = OpenWal(path);
    Exec(db, "CREATE TABLE t(id INTEGER PRIMARY KEY, doc BLOB)");
    sqlite3_close(db);
  }
  int acks[2];
  ASSERT_EQ(pipe(acks), 0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {  // commits as fast as it can, and says so after each
    close(acks[0]);
    sqlite3* db = nullptr;
    if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE, WalVfsName()) != SQLITE_OK) _exit(2);
    sqlite3_exec(db, "PRAGMA synchronous=NORMAL", nullptr, nullptr, nullptr);
    for (int32_t i = 1;; ++i) {
      const std::string sql = "INSERT INTO t VALUES(" + std::to_string(i) + ", randomblob(27000))";
      if (sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr) != SQLITE_OK) _exit(3);
      if (write(acks[1], &i, sizeof i) != sizeof i) _exit(4);
    }
  }
  close(acks[1]);
  int32_t last = 0;
  int32_t ack = 0;
  while (last < 300 && read(acks[0], &ack, sizeof ack) == sizeof ack) last = ack;
  kill(child, SIGKILL);
  while (read(acks[0], &ack, sizeof ack) == sizeof ack) last = ack;  // those sent before it died
  close(acks[0]);
  int status = 0;
  waitpid(child, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the writer stopped by itself, status " << status;
  ASSERT_GE(last, 300);
  sqlite3* plain = Open(path, nullptr);
  EXPECT_EQ(QueryText(plain, "PRAGMA integrity_check"), "ok");
  const int64_t n = Query(plain, "SELECT count(*) FROM t");
  EXPECT_GE(n, last);      // every acknowledged commit is there
  EXPECT_LE(n, last + 1);  // and at most the one that was being acknowledged
  EXPECT_EQ(Query(plain, "SELECT max(id) FROM t"), n);
  sqlite3_close(plain);
}

}  // namespace
}  // namespace tells
