// What each tells program sets up first thing in main().
#pragma once

#include <cstddef>
#include <cstdint>

namespace tells {

// Turns off abseil's mutex deadlock detection (Debian builds abseil without NDEBUG, so
// every absl::Mutex that gRPC locks would update a lock graph) and keeps freed heap memory
// for reuse instead of handing it back to the kernel and faulting it in again (see
// runtime.cc). With mapped_heap > 0 all threads share one heap, whose first mapped_heap
// bytes (at most 16 MB, the pad it keeps) are mapped in at once (the coordinator, the
// client); 0 keeps glibc's heap per thread (the worker, whose training slots would contend
// for one). Only the first mapped_at_start bytes of them are mapped in now; the rest when
// MapInRestOfHeap is called. Call before any thread starts.
void SetUpProcess(size_t mapped_heap, size_t mapped_at_start = SIZE_MAX);

// Maps in the part of the heap SetUpProcess left (once a program's start, which waits for
// it, is over: the coordinator's once it listens). Call at most once, from one thread.
void MapInRestOfHeap();

// Hands the heap's free memory back to the kernel when there is a lot of it (after a big
// sweep's transient plan, say), keeping the top pad that SetUpProcess mapped in.
void ReleaseFreeHeap();

// Names the calling thread (at most 15 characters) for top -H, ps -L, perf and gdb.
void NameThisThread(const char* name);

}  // namespace tells
