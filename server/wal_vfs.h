// An SQLite VFS over the platform's own ("unix") that spends far fewer system calls on
// the write-ahead log, where the coordinator's store spends most of its own.
//
// SQLite writes each WAL frame with two calls (a 24-byte header, then the page) and a
// checkpoint reads each frame's page with one. On the virtual machines tells runs on a
// call costs a few microseconds whatever its size, and one 1,000-job sweep makes ~45,000
// of them. This VFS:
//  - gathers a transaction's frames, which SQLite writes one after another, and hands
//    them to the kernel in one write when the commit frame is complete: before SQLite
//    goes on to publish the commit in the shared WAL index, so that no other connection
//    can see a frame the file does not have yet, and a failed write is SQLite's to report
//    (it rolls the transaction back) exactly as if its own write had failed;
//  - gathers the runs of adjacent pages a checkpoint writes into the database file, once
//    the space the checkpoint needs is reserved (with fallocate, so that the pages that
//    grow the file are written once, not after zeros); should the last such write fail anyway
//    (SQLite has no call left that could report it), every file of the VFS refuses to be
//    read or written until the program restarts, so nothing trusts a page the database
//    file lacks, and the restart recovers the pages from the WAL;
//  - reads ahead when a connection reads a WAL's pages in order (a checkpoint copying a
//    transaction's pages), serving the next reads from memory. What it read is used only
//    until anything in the process takes or drops a lock, touches the WAL index, or
//    writes a WAL: the frames a checkpoint copies cannot change before then.
// Everything else goes straight to the platform's VFS. A kill at any moment loses at most
// a transaction that was not committed yet.
#pragma once

#include <cstdint>

namespace tells {

// The VFS's name for sqlite3_open_v2, registered (not as the default) on the first call.
const char* WalVfsName();

// What the VFS has done since the process started, for tests and benchmarks.
struct WalVfsStats {
  uint64_t wal_writes = 0;         // WAL writes SQLite asked for
  uint64_t wal_write_calls = 0;    // writes made to the file for them
  uint64_t commit_flushes = 0;     // flushes made when a commit frame was complete
  uint64_t late_flushes = 0;       // flushes left for the WAL index barrier (should be 0)
  uint64_t wal_reads = 0;          // WAL reads SQLite asked for
  uint64_t wal_read_calls = 0;     // reads made from the file for them
  uint64_t buffered_bytes = 0;     // bytes gathered and not yet written, over all WALs
  uint64_t db_writes = 0;          // database-file writes SQLite asked for
  uint64_t db_write_calls = 0;     // writes made to the file for them
  uint64_t space_allocated = 0;    // bytes a checkpoint reserved with fallocate
  uint64_t space_zero_filled = 0;  // bytes it reserved by writing zeros (no fallocate there)
  bool poisoned = false;           // a checkpoint's last gathered write failed: see wal_vfs.cc
};
WalVfsStats GetWalVfsStats();

// Tests only: make the flush at the end of a checkpoint's copy fail (as a full or broken
// disk would), forget the poisoning that follows (as a restart does), and have the space
// a checkpoint asks for refused (as a full disk would).
void FailCheckpointEndForTest(bool fail);
void ClearPoisonForTest();
void RefuseSpaceForTest(bool refuse);

}  // namespace tells
