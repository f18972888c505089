#include "common/runtime.h"

#include <malloc.h>
#include <pthread.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdint>

#include "absl/synchronization/mutex.h"

#ifndef MADV_POPULATE_WRITE
#define MADV_POPULATE_WRITE 23  // Linux 5.14; older kernels refuse it and nothing changes
#endif

namespace tells {

namespace {

constexpr size_t kTopPad = size_t{16} << 20;

// What MapInHeapTop left for MapInRestOfHeap: [g_later_from, g_later_to).
char* g_later_from = nullptr;
char* g_later_to = nullptr;

// Grows the heap by its top pad now and has the kernel map its first `now` bytes in with
// one call (the rest is left for MapInRestOfHeap). Touching a fresh page costs a fault
// each (10-15 us on the virtual machines the figures were taken on, README "Speed");
// MADV_POPULATE_WRITE maps them for ~1 us a page. The blocks go back to the top of the
// heap, which keeps its pad.
void MapInHeapTop(size_t now) {
  auto* const before = static_cast<char*>(sbrk(0));
  std::array<void*, 8> blocks{};  // each below the mmap threshold: from the heap's top
  size_t used = 0;
  while (used < blocks.size() && static_cast<char*>(sbrk(0)) == before) blocks[used++] = malloc(64 << 10);
  auto* const after = static_cast<char*>(sbrk(0));
  const auto page = static_cast<uintptr_t>(sysconf(_SC_PAGESIZE));
  char* const from = before + (page - reinterpret_cast<uintptr_t>(before) % page) % page;
  if (after > from) {
    const size_t n = std::min(static_cast<size_t>(after - from), (now + page - 1) / page * page);
    madvise(from, n, MADV_POPULATE_WRITE);
    g_later_from = from + n;
    g_later_to = after;
  }
  for (size_t i = 0; i < used; ++i) free(blocks[i]);
}

}  // namespace

void SetUpProcess(size_t mapped_heap, size_t mapped_at_start) {
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  // A coordinator or worker allocates and frees a result document (~30 KB) and its gRPC
  // buffers per job. With glibc's default the heap grows by what each allocation needs
  // and shrinks again as soon as 128 KB are free at its top, so the same pages are
  // handed back to the kernel and faulted in again job after job; on a virtual machine
  // each fault costs microseconds. Growing it 16 MB at a time, and keeping that much
  // when it shrinks, cut the stack's CPU beyond the jobs by ~10% (docs/speed-history.md). The
  // coordinator's RSS with 100,000 jobs is unchanged (service_bench); the larger trim and
  // mmap thresholds tried with it added ~20 MB there and nothing here.
  if (mapped_heap > 0) {
    // One heap for every thread (gRPC's threads would each grow an arena of their own and
    // fault its pages in one by one), its first pages mapped in now.
    mallopt(M_ARENA_MAX, 1);
    mallopt(M_TOP_PAD, static_cast<int>(std::min(mapped_heap, kTopPad)));
    MapInHeapTop(std::min(mapped_heap, mapped_at_start));
  }
  mallopt(M_TOP_PAD, static_cast<int>(kTopPad));
}

void MapInRestOfHeap() {
  // Pages the program has touched since are skipped; a range the heap has given back
  // meanwhile is refused (ENOMEM) and nothing else happens.
  if (g_later_to > g_later_from)
    madvise(g_later_from, static_cast<size_t>(g_later_to - g_later_from), MADV_POPULATE_WRITE);
  g_later_from = g_later_to = nullptr;
}

void ReleaseFreeHeap() {
  // Below 2 pads of free memory this would only unmap pages the next jobs fault in again.
  if (mallinfo2().fordblks > 2 * kTopPad) malloc_trim(kTopPad);
}

void NameThisThread(const char* name) { pthread_setname_np(pthread_self(), name); }

}  // namespace tells
