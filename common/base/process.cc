#include "common/base/process.h"

#include <pthread.h>

#include "absl/synchronization/mutex.h"

namespace tells {

void SetUpProcess() { absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore); }

void NameThisThread(const char* name) { pthread_setname_np(pthread_self(), name); }

}  // namespace tells
