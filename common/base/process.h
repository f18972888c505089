// What each tells program sets up first in main(), and thread names.
#pragma once

namespace tells {

// Turns off abseil's mutex deadlock detection: Debian builds abseil without NDEBUG, so
// every absl::Mutex that gRPC locks would otherwise update a lock graph. Call before any
// thread starts.
void SetUpProcess();

// Names the calling thread (at most 15 characters) for top -H, ps -L, perf and gdb.
void NameThisThread(const char* name);

}  // namespace tells
