#include "common/runtime.h"

#include <malloc.h>
#include <pthread.h>

#include "absl/synchronization/mutex.h"

namespace tells {

void SetUpProcess() {
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  // A coordinator or worker allocates and frees a result document (~30 KB) and its gRPC
  // buffers per job. With glibc's default the heap grows by what each allocation needs
  // and shrinks again as soon as 128 KB are free at its top, so the same pages are
  // handed back to the kernel and faulted in again job after job; on a virtual machine
  // each fault costs microseconds. Growing it 16 MB at a time, and keeping that much
  // when it shrinks, cut the stack's CPU beyond the jobs by ~10% (docs/speed-history.md). The
  // coordinator's RSS with 100,000 jobs is unchanged (service_bench); the larger trim and
  // mmap thresholds tried with it added ~20 MB there and nothing here.
  mallopt(M_TOP_PAD, 16 << 20);
}

void NameThisThread(const char* name) { pthread_setname_np(pthread_self(), name); }

}  // namespace tells
