// What each tells program sets up first thing in main().
#pragma once

namespace tells {

// Turns off abseil's mutex deadlock detection (Debian builds abseil without NDEBUG, so
// every absl::Mutex that gRPC locks would update a lock graph) and keeps freed heap memory
// for reuse instead of handing it back to the kernel and faulting it in again (see
// runtime.cc). Call before any thread starts.
void SetUpProcess();

// Names the calling thread (at most 15 characters) for top -H, ps -L, perf and gdb.
void NameThisThread(const char* name);

}  // namespace tells
