#include "server/wal_vfs.h"

#include <dirent.h>
#include <fcntl.h>
#include <sqlite3.h>
#include <sys/stat.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <new>
#include <vector>

namespace tells {
namespace {

constexpr int kFrameHeader = 24;        // bytes before each page in a WAL frame
constexpr size_t kMaxGather = 1 << 20;  // written out at the latest when this much is gathered
constexpr size_t kMaxFrame = kFrameHeader + (64 << 10);  // SQLite's largest page, with its header
// The most handed to the platform's VFS in one call: its reads and writes keep only the
// low 17 bits of a length (SQLite itself never asks for more than a 64 KiB page).
constexpr size_t kMaxCall = 124 << 10;
constexpr size_t kMaxAhead = kMaxCall;      // the most read ahead at once
constexpr int kSkip = 4;                    // frames a read in order may skip
constexpr size_t kKeepCapacity = 64 << 10;  // read-ahead buffers larger than this are freed once empty

std::atomic<uint64_t> g_wal_writes{0}, g_wal_write_calls{0}, g_commit_flushes{0}, g_late_flushes{0},
    g_wal_reads{0}, g_wal_read_calls{0}, g_buffered{0}, g_db_writes{0}, g_db_write_calls{0}, g_allocated{0},
    g_zero_filled{0};

// Set when a checkpoint's gathered database writes failed where SQLite could not be told
// (see FlushCheckpoint): from then on every file of this VFS refuses to be read or written,
// so nothing trusts pages the database file may not have. A restart recovers: the first
// connection rebuilds the WAL index from the WAL, which still holds every page.
std::atomic<int> g_poison{SQLITE_OK};
std::atomic<bool> g_fail_checkpoint_end{false};  // tests: the flush at a checkpoint's end fails
std::atomic<bool> g_refuse_space{false};         // tests: a size hint's space cannot be had

// Bumped by everything that could change what a WAL holds or what may be read from it:
// read-ahead taken at one value is used only while it is still that value.
std::atomic<uint64_t> g_generation{0};
void Bump() { g_generation.fetch_add(1, std::memory_order_acq_rel); }

sqlite3_vfs* g_root = nullptr;  // the platform's VFS

struct State {
  std::mutex mu;  // a WAL's: its connection's thread, and FlushAllWals from any other
  bool wal = false;
  bool db = false;          // a main database file
  bool checkpoint = false;  // db: between SQLite's CKPT_START and CKPT_DONE on this file
  bool gather_db = false;   // db: this checkpoint's writes are gathered
  // Frames gathered for one write: `gathered` holds the bytes of [start, start + size).
  std::vector<char> gathered;
  sqlite3_int64 start = 0;
  bool commit_header = false;  // the last write was a commit frame's header: its page is next
  int sticky = SQLITE_OK;      // a write that failed where SQLite could not be told
  // Read-ahead: `ahead` holds [ahead_start, ahead_start + size) as of `ahead_generation`.
  std::vector<char> ahead;
  sqlite3_int64 ahead_start = 0;
  uint64_t ahead_generation = 0;
  sqlite3_int64 size = 0;  // the file's size as of size_generation, to read ahead no further
  uint64_t size_generation = ~uint64_t{0};
  sqlite3_int64 last_end = -1;  // where the previous read ended
  int run = 0;                  // reads in order so far
  // db: the file's identity, to find a descriptor of the platform's on it (Reserve).
  dev_t dev = 0;
  ino_t ino = 0;
  int fd = -1;  // the last one found
};

struct File {
  sqlite3_file base;   // must come first: SQLite hands this pointer back
  sqlite3_file* real;  // the platform's file, in the same allocation, after this struct
  State* state;
};

constexpr int kFileSize = static_cast<int>((sizeof(File) + 7) / 8 * 8);

File* Cast(sqlite3_file* f) { return reinterpret_cast<File*>(f); }
const sqlite3_io_methods* Real(File* f) { return f->real->pMethods; }

void Release(std::vector<char>& v) {
  if (v.capacity() > kKeepCapacity) {
    std::vector<char>().swap(v);
  } else {
    v.clear();
  }
}

// Writes what is gathered. The bytes are dropped whatever the outcome: after a failed
// write SQLite abandons the transaction they belong to and writes it again from scratch.
int Flush(File* f) {
  State& s = *f->state;
  if (s.gathered.empty()) return SQLITE_OK;
  if (s.wal) Bump();  // before and after: a read-ahead overlapping this write is never used
  int rc = SQLITE_OK;
  for (size_t done = 0; done < s.gathered.size() && rc == SQLITE_OK; done += kMaxCall) {
    const size_t n = std::min(kMaxCall, s.gathered.size() - done);
    rc = Real(f)->xWrite(f->real, s.gathered.data() + done, static_cast<int>(n),
                         s.start + static_cast<sqlite3_int64>(done));
    (s.wal ? g_wal_write_calls : g_db_write_calls).fetch_add(1, std::memory_order_relaxed);
  }
  if (s.wal) {
    Bump();
    g_buffered.fetch_sub(s.gathered.size(), std::memory_order_relaxed);
  }
  s.gathered.clear();  // its capacity is kept: see Write
  return rc;
}

int FlushFirst(File* f) {
  if (f->state->sticky != SQLITE_OK) return f->state->sticky;
  return Flush(f);
}

int Poisoned() { return g_poison.load(std::memory_order_acquire); }

// The same, for the methods that do not otherwise touch the state; they fail once the
// VFS is poisoned.
int FlushLocked(File* f) {
  if (int rc = Poisoned(); rc != SQLITE_OK) return rc;
  if (!f->state->wal && !f->state->db) return SQLITE_OK;
  std::lock_guard lock(f->state->mu);
  return FlushFirst(f);
}

// The end of a checkpoint's copy loop (SQLITE_FCNTL_CKPT_DONE, whose result SQLite
// ignores): what is gathered must be in the file before SQLite records the pages as
// copied, and a failure here cannot be reported. The space was reserved beforehand, so
// this does not fail for want of it; should it fail anyway, the VFS is poisoned.
void FlushCheckpoint(File* f) {
  State& s = *f->state;
  int rc = g_fail_checkpoint_end.load() && !s.gathered.empty() ? SQLITE_IOERR_WRITE : Flush(f);
  if (rc != SQLITE_OK) {
    s.gathered.clear();
    int expected = SQLITE_OK;
    g_poison.compare_exchange_strong(expected, SQLITE_IOERR_WRITE);
    sqlite3_log(rc, "tells WAL VFS: a checkpoint's write failed where SQLite cannot be told");
    std::fprintf(stderr,
                 "tells WAL VFS: a checkpoint's write to the database file failed (SQLite error %d); the "
                 "store refuses all work until the program restarts (no commit is lost)\n",
                 rc);
  }
  s.checkpoint = false;
  s.gather_db = false;
}

// A frame header is a commit's if its second field (the database size after the commit,
// big-endian) is not zero.
bool IsCommitHeader(const void* p, int amount) {
  if (amount != kFrameHeader) return false;
  const auto* b = static_cast<const unsigned char*>(p);
  return (b[4] | b[5] | b[6] | b[7]) != 0;
}

std::mutex g_files_mu;
std::vector<File*> g_wal_files;  // every open WAL, for FlushAllWals

int Close(sqlite3_file* file) {
  File* f = Cast(file);
  int rc = SQLITE_OK;
  if (f->state->db) {
    std::lock_guard lock(f->state->mu);
    rc = Poisoned() != SQLITE_OK ? Poisoned() : Flush(f);
  }
  if (f->state->wal) {
    {
      std::lock_guard lock(f->state->mu);
      rc = FlushFirst(f);
    }
    std::lock_guard lock(g_files_mu);
    g_wal_files.erase(std::remove(g_wal_files.begin(), g_wal_files.end(), f), g_wal_files.end());
  }
  const int closed = Real(f)->xClose(f->real);
  if (rc == SQLITE_OK) rc = closed;
  delete f->state;
  f->state = nullptr;
  return rc;
}

int Read(sqlite3_file* file, void* out, int amount, sqlite3_int64 offset) {
  File* f = Cast(file);
  State& s = *f->state;
  if (int rc = Poisoned(); rc != SQLITE_OK) return rc;
  if (!s.wal) {
    if (s.db) {
      std::lock_guard lock(s.mu);
      if (int rc = Flush(f); rc != SQLITE_OK) return rc;
    }
    return Real(f)->xRead(f->real, out, amount, offset);
  }
  std::lock_guard lock(s.mu);
  if (int rc = FlushFirst(f); rc != SQLITE_OK) return rc;
  g_wal_reads.fetch_add(1, std::memory_order_relaxed);
  const auto n = static_cast<sqlite3_int64>(amount);
  if (!s.ahead.empty() && s.ahead_generation == g_generation.load(std::memory_order_acquire) &&
      offset >= s.ahead_start && offset + n <= s.ahead_start + static_cast<sqlite3_int64>(s.ahead.size())) {
    std::memcpy(out, s.ahead.data() + (offset - s.ahead_start), static_cast<size_t>(amount));
    s.last_end = offset + n;
    return SQLITE_OK;
  }
  // In order: at most a few frames after the previous read (a checkpoint copies pages in
  // page order, and a transaction's new pages lie in the WAL in that order, a page or two
  // of the next transaction between them).
  const bool in_order =
      offset >= s.last_end && offset - s.last_end <= kSkip * (n + kFrameHeader) + kFrameHeader;
  s.run = in_order ? s.run + 1 : 0;
  s.last_end = offset + n;
  Release(s.ahead);
  g_wal_read_calls.fetch_add(1, std::memory_order_relaxed);
  if (s.run == 0) return Real(f)->xRead(f->real, out, amount, offset);
  // 8 frames' worth at first, doubling while the reads stay in order.
  const size_t want =
      std::min(kMaxAhead, static_cast<size_t>(n + kFrameHeader) * (size_t{8} << std::min(s.run - 1, 3)));
  const uint64_t generation = g_generation.load(std::memory_order_acquire);
  if (s.size_generation != generation) {
    if (int rc = Real(f)->xFileSize(f->real, &s.size); rc != SQLITE_OK) return rc;
    s.size_generation = generation;
  }
  if (offset + n >= s.size) return Real(f)->xRead(f->real, out, amount, offset);  // nothing after it
  const auto length = static_cast<size_t>(std::min(static_cast<sqlite3_int64>(want), s.size - offset));
  s.ahead.resize(length);
  const int rc = Real(f)->xRead(f->real, s.ahead.data(), static_cast<int>(length), offset);
  if (rc != SQLITE_OK) {  // the file shrank meanwhile, most likely: read just what was asked
    Release(s.ahead);
    return Real(f)->xRead(f->real, out, amount, offset);
  }
  s.ahead_start = offset;
  s.ahead_generation = generation;
  std::memcpy(out, s.ahead.data(), static_cast<size_t>(amount));
  return SQLITE_OK;
}

// A checkpoint copies pages into the database file one write each, in page order, and
// most of them extend the file (the pages a sweep's results add): runs of adjacent pages
// are gathered into one write. A gathered write fails where SQLite hears of it (the next
// write, a sync, a read, any lock or file control), except the last, at the end of the
// copy (FlushCheckpoint): so pages are gathered only once the space the checkpoint needs
// is reserved (SQLITE_FCNTL_SIZE_HINT, see FileControl), and a failure there anyway
// poisons the VFS.
int WriteDatabase(File* f, const void* data, int amount, sqlite3_int64 offset) {
  State& s = *f->state;
  std::lock_guard lock(s.mu);
  g_db_writes.fetch_add(1, std::memory_order_relaxed);
  const auto end = s.start + static_cast<sqlite3_int64>(s.gathered.size());
  if (!s.gathered.empty() &&
      (offset != end || s.gathered.size() + static_cast<size_t>(amount) > kMaxGather)) {
    if (int rc = Flush(f); rc != SQLITE_OK) return rc;
  }
  if (!s.gather_db) {
    g_db_write_calls.fetch_add(1, std::memory_order_relaxed);
    return Real(f)->xWrite(f->real, data, amount, offset);
  }
  if (s.gathered.empty()) s.start = offset;
  if (s.gathered.capacity() < kMaxGather + kMaxFrame) s.gathered.reserve(kMaxGather + kMaxFrame);
  const auto* bytes = static_cast<const char*>(data);
  s.gathered.insert(s.gathered.end(), bytes, bytes + amount);
  return SQLITE_OK;
}

int Write(sqlite3_file* file, const void* data, int amount, sqlite3_int64 offset) {
  File* f = Cast(file);
  State& s = *f->state;
  if (int rc = Poisoned(); rc != SQLITE_OK) return rc;
  if (s.db) return WriteDatabase(f, data, amount, offset);
  if (!s.wal) return Real(f)->xWrite(f->real, data, amount, offset);
  std::lock_guard lock(s.mu);
  if (s.sticky != SQLITE_OK) return s.sticky;
  g_wal_writes.fetch_add(1, std::memory_order_relaxed);
  Release(s.ahead);
  const auto end = s.start + static_cast<sqlite3_int64>(s.gathered.size());
  if (!s.gathered.empty() &&
      (offset != end || s.gathered.size() + static_cast<size_t>(amount) > kMaxGather)) {
    if (int rc = Flush(f); rc != SQLITE_OK) return rc;
  }
  if (s.gathered.empty()) s.start = offset;
  // The buffer is made its largest once and kept (~1 MB per connection that writes a
  // WAL): grown and freed with each transaction, it cost a commit of a few hundred KB
  // its reallocations and a page fault per fresh 4 KB (~5% of a submit's time here).
  if (s.gathered.capacity() < kMaxGather + kMaxFrame) s.gathered.reserve(kMaxGather + kMaxFrame);
  const auto* bytes = static_cast<const char*>(data);
  s.gathered.insert(s.gathered.end(), bytes, bytes + amount);
  g_buffered.fetch_add(static_cast<uint64_t>(amount), std::memory_order_relaxed);
  if (s.commit_header) {  // the commit frame is complete: out before SQLite publishes it
    s.commit_header = false;
    g_commit_flushes.fetch_add(1, std::memory_order_relaxed);
    return Flush(f);
  }
  s.commit_header = IsCommitHeader(data, amount);
  return SQLITE_OK;
}

int Truncate(sqlite3_file* file, sqlite3_int64 size) {
  File* f = Cast(file);
  if (int rc = FlushLocked(f); rc != SQLITE_OK) return rc;
  if (f->state->wal) {
    std::lock_guard lock(f->state->mu);
    if (int rc = FlushFirst(f); rc != SQLITE_OK) return rc;
    Release(f->state->ahead);
  }
  Bump();
  return Real(f)->xTruncate(f->real, size);
}

int Sync(sqlite3_file* file, int flags) {
  File* f = Cast(file);
  if (int rc = FlushLocked(f); rc != SQLITE_OK) return rc;
  return Real(f)->xSync(f->real, flags);
}

int FileSize(sqlite3_file* file, sqlite3_int64* size) {
  File* f = Cast(file);
  if (int rc = FlushLocked(f); rc != SQLITE_OK) return rc;
  return Real(f)->xFileSize(f->real, size);
}

int Lock(sqlite3_file* file, int level) {
  File* f = Cast(file);
  if (int rc = FlushLocked(f); rc != SQLITE_OK) return rc;
  Bump();
  return Real(f)->xLock(f->real, level);
}

int Unlock(sqlite3_file* file, int level) {
  File* f = Cast(file);
  if (int rc = FlushLocked(f); rc != SQLITE_OK && Poisoned() == SQLITE_OK) return rc;
  Bump();
  return Real(f)->xUnlock(f->real, level);
}

int CheckReservedLock(sqlite3_file* file, int* out) {
  File* f = Cast(file);
  return Real(f)->xCheckReservedLock(f->real, out);
}

// A descriptor open for writing on the database file, which the platform's VFS opened
// (its file is opaque): found once among the process's, and checked again on every use.
// -1 if there is none. It is never closed here: closing any descriptor of a file drops
// every POSIX lock the process holds on it.
int WritableDescriptor(State& s) {
  auto matches = [&](int fd) {
    struct stat st {};
    return fd >= 0 && fstat(fd, &st) == 0 && st.st_dev == s.dev && st.st_ino == s.ino &&
           (fcntl(fd, F_GETFL) & O_ACCMODE) != O_RDONLY;
  };
  if (s.ino == 0) return -1;
  if (matches(s.fd)) return s.fd;
  s.fd = -1;
  DIR* dir = opendir("/proc/self/fd");
  if (dir == nullptr) return -1;
  while (const dirent* e = readdir(dir)) {
    char* end = nullptr;
    const long fd = std::strtol(e->d_name, &end, 10);
    if (end != e->d_name && *end == '\0' && fd != dirfd(dir) && matches(static_cast<int>(fd))) {
      s.fd = static_cast<int>(fd);
      break;
    }
  }
  closedir(dir);
  return s.fd;
}

// Grows a database file to `size` bytes so that its filesystem has given it the space
// (Debian's SQLite, built without posix_fallocate, would write a byte per 4 KB block for
// a size hint): with fallocate where the filesystem has it, else with zeros in large
// writes (which the checkpoint's pages then write over: twice the bytes). True if the
// file now has it. A file left longer by a failure is one SQLite handles (it does not
// read past the database's size).
bool Reserve(File* f, sqlite3_int64 size) {
  if (g_refuse_space.load()) return false;
  sqlite3_int64 have = 0;
  if (Real(f)->xFileSize(f->real, &have) != SQLITE_OK) return false;
  if (have >= size) return true;
  if (const int fd = WritableDescriptor(*f->state); fd >= 0) {
    if (fallocate(fd, 0, have, size - have) == 0) {
      g_allocated.fetch_add(static_cast<uint64_t>(size - have), std::memory_order_relaxed);
      return true;
    }
    if (errno == ENOSPC || errno == EDQUOT || errno == EFBIG) return false;
  }
  static const std::vector<char> zeros(kMaxCall, 0);
  while (have < size) {
    const auto n = static_cast<int>(std::min(static_cast<sqlite3_int64>(kMaxCall), size - have));
    if (Real(f)->xWrite(f->real, zeros.data(), n, have) != SQLITE_OK) return false;
    g_db_write_calls.fetch_add(1, std::memory_order_relaxed);
    g_zero_filled.fetch_add(static_cast<uint64_t>(n), std::memory_order_relaxed);
    have += n;
  }
  return true;
}

int FileControl(sqlite3_file* file, int op, void* arg) {
  File* f = Cast(file);
  State& s = *f->state;
  if (s.db && op == SQLITE_FCNTL_CKPT_DONE) {
    {
      std::lock_guard lock(s.mu);
      FlushCheckpoint(f);
    }
    return Real(f)->xFileControl(f->real, op, arg);
  }
  if (int rc = FlushLocked(f); rc != SQLITE_OK) return rc;
  Bump();
  const int rc = Real(f)->xFileControl(f->real, op, arg);
  if (s.db && op == SQLITE_FCNTL_CKPT_START) {
    // Pages that overwrite the file need no new space: gathered unless the file must grow
    // and that space cannot be had (below).
    s.checkpoint = true;
    s.gather_db = true;
  } else if (s.db && op == SQLITE_FCNTL_SIZE_HINT && s.checkpoint) {
    // The checkpoint will grow the file to this size. Only once the file has that space
    // are its writes gathered, so that the last of them cannot fail for want of it.
    s.gather_db = Reserve(f, *static_cast<const sqlite3_int64*>(arg));
  }
  return rc;
}

int SectorSize(sqlite3_file* file) {
  File* f = Cast(file);
  return Real(f)->xSectorSize(f->real);
}

int DeviceCharacteristics(sqlite3_file* file) {
  File* f = Cast(file);
  return Real(f)->xDeviceCharacteristics(f->real);
}

// The WAL index (shared memory) belongs to the database file, not the WAL's. Every WAL in
// the process is written out before SQLite orders its header writes, should a commit
// frame ever not have been recognised: a safety net that cannot report a failed write
// (GetWalVfsStats counts its flushes; a test checks SQLite's commits leave it none).
void FlushAllWals() {
  if (g_buffered.load(std::memory_order_acquire) == 0) return;
  std::lock_guard lock(g_files_mu);
  for (File* w : g_wal_files) {
    std::lock_guard file_lock(w->state->mu);
    if (w->state->gathered.empty()) continue;
    g_late_flushes.fetch_add(1, std::memory_order_relaxed);
    if (int rc = Flush(w); rc != SQLITE_OK) {
      w->state->sticky = rc;  // the next call on that WAL fails, and so does its transaction
      sqlite3_log(rc, "tells WAL VFS: a write left for the WAL index barrier failed");
    }
  }
}

int ShmMap(sqlite3_file* file, int page, int page_size, int extend, void volatile** out) {
  File* f = Cast(file);
  if (int rc = Poisoned(); rc != SQLITE_OK) return rc;
  Bump();
  return Real(f)->xShmMap(f->real, page, page_size, extend, out);
}

int ShmLock(sqlite3_file* file, int offset, int n, int flags) {
  File* f = Cast(file);
  if (int rc = Poisoned(); rc != SQLITE_OK && (flags & SQLITE_SHM_LOCK) != 0) return rc;
  Bump();
  return Real(f)->xShmLock(f->real, offset, n, flags);
}

void ShmBarrier(sqlite3_file* file) {
  File* f = Cast(file);
  FlushAllWals();
  Bump();
  Real(f)->xShmBarrier(f->real);
}

int ShmUnmap(sqlite3_file* file, int delete_flag) {
  File* f = Cast(file);
  Bump();
  return Real(f)->xShmUnmap(f->real, delete_flag);
}

int Fetch(sqlite3_file* file, sqlite3_int64 offset, int amount, void** out) {
  File* f = Cast(file);
  if (int rc = FlushLocked(f); rc != SQLITE_OK) return rc;
  return Real(f)->xFetch(f->real, offset, amount, out);
}

int Unfetch(sqlite3_file* file, sqlite3_int64 offset, void* p) {
  File* f = Cast(file);
  return Real(f)->xUnfetch(f->real, offset, p);
}

const sqlite3_io_methods kMethods = {
    3,
    Close,
    Read,
    Write,
    Truncate,
    Sync,
    FileSize,
    Lock,
    Unlock,
    CheckReservedLock,
    FileControl,
    SectorSize,
    DeviceCharacteristics,
    ShmMap,
    ShmLock,
    ShmBarrier,
    ShmUnmap,
    Fetch,
    Unfetch,
};

int Open(sqlite3_vfs* /*vfs*/, sqlite3_filename name, sqlite3_file* file, int flags, int* out_flags) {
  File* f = Cast(file);
  f->real = reinterpret_cast<sqlite3_file*>(reinterpret_cast<char*>(file) + kFileSize);
  f->real->pMethods = nullptr;
  f->state = nullptr;
  file->pMethods = nullptr;
  const int rc = g_root->xOpen(g_root, name, f->real, flags, out_flags);
  if (rc != SQLITE_OK) {
    if (f->real->pMethods != nullptr) f->real->pMethods->xClose(f->real);
    return rc;
  }
  if (f->real->pMethods->iVersion < 3) {  // not a VFS this one knows how to wrap
    f->real->pMethods->xClose(f->real);
    return SQLITE_CANTOPEN;
  }
  f->state = new (std::nothrow) State;
  if (f->state == nullptr) {
    f->real->pMethods->xClose(f->real);
    return SQLITE_NOMEM;
  }
  f->state->wal = (flags & SQLITE_OPEN_WAL) != 0;
  f->state->db = (flags & SQLITE_OPEN_MAIN_DB) != 0;
  if (struct stat st{}; f->state->db && name != nullptr && stat(name, &st) == 0) {
    f->state->dev = st.st_dev;
    f->state->ino = st.st_ino;
  }
  if (f->state->wal) {
    std::lock_guard lock(g_files_mu);
    g_wal_files.push_back(f);
  }
  file->pMethods = &kMethods;
  return SQLITE_OK;
}

// The rest of the VFS is the platform's, called with its own sqlite3_vfs.
int Delete(sqlite3_vfs*, const char* name, int sync_dir) { return g_root->xDelete(g_root, name, sync_dir); }
int Access(sqlite3_vfs*, const char* name, int flags, int* out) {
  return g_root->xAccess(g_root, name, flags, out);
}
int FullPathname(sqlite3_vfs*, const char* name, int n, char* out) {
  return g_root->xFullPathname(g_root, name, n, out);
}
void* DlOpen(sqlite3_vfs*, const char* name) { return g_root->xDlOpen(g_root, name); }
void DlError(sqlite3_vfs*, int n, char* out) { g_root->xDlError(g_root, n, out); }
void (*DlSym(sqlite3_vfs*, void* handle, const char* symbol))(void) {
  return g_root->xDlSym(g_root, handle, symbol);
}
void DlClose(sqlite3_vfs*, void* handle) { g_root->xDlClose(g_root, handle); }
int Randomness(sqlite3_vfs*, int n, char* out) { return g_root->xRandomness(g_root, n, out); }
int Sleep(sqlite3_vfs*, int us) { return g_root->xSleep(g_root, us); }
int CurrentTime(sqlite3_vfs*, double* out) { return g_root->xCurrentTime(g_root, out); }
int GetLastError(sqlite3_vfs*, int n, char* out) { return g_root->xGetLastError(g_root, n, out); }
int CurrentTimeInt64(sqlite3_vfs*, sqlite3_int64* out) { return g_root->xCurrentTimeInt64(g_root, out); }

sqlite3_vfs g_vfs;

}  // namespace

const char* WalVfsName() {
  static std::once_flag once;
  std::call_once(once, [] {
    sqlite3_initialize();
    g_root = sqlite3_vfs_find(nullptr);
    g_vfs = sqlite3_vfs{};
    g_vfs.iVersion = 2;
    g_vfs.szOsFile = kFileSize + g_root->szOsFile;
    g_vfs.mxPathname = g_root->mxPathname;
    g_vfs.zName = "tells-wal";
    g_vfs.xOpen = Open;
    g_vfs.xDelete = Delete;
    g_vfs.xAccess = Access;
    g_vfs.xFullPathname = FullPathname;
    g_vfs.xDlOpen = DlOpen;
    g_vfs.xDlError = DlError;
    g_vfs.xDlSym = DlSym;
    g_vfs.xDlClose = DlClose;
    g_vfs.xRandomness = Randomness;
    g_vfs.xSleep = Sleep;
    g_vfs.xCurrentTime = CurrentTime;
    g_vfs.xGetLastError = GetLastError;
    g_vfs.xCurrentTimeInt64 = CurrentTimeInt64;
    sqlite3_vfs_register(&g_vfs, 0);
  });
  return g_vfs.zName;
}

WalVfsStats GetWalVfsStats() {
  WalVfsStats s;
  s.wal_writes = g_wal_writes.load();
  s.wal_write_calls = g_wal_write_calls.load();
  s.commit_flushes = g_commit_flushes.load();
  s.late_flushes = g_late_flushes.load();
  s.wal_reads = g_wal_reads.load();
  s.wal_read_calls = g_wal_read_calls.load();
  s.buffered_bytes = g_buffered.load();
  s.db_writes = g_db_writes.load();
  s.db_write_calls = g_db_write_calls.load();
  s.space_allocated = g_allocated.load();
  s.space_zero_filled = g_zero_filled.load();
  s.poisoned = g_poison.load() != SQLITE_OK;
  return s;
}

void FailCheckpointEndForTest(bool fail) { g_fail_checkpoint_end = fail; }
void ClearPoisonForTest() { g_poison = SQLITE_OK; }
void RefuseSpaceForTest(bool refuse) { g_refuse_space = refuse; }

}  // namespace tells
