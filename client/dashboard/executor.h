// One thread that computes the dashboard's API replies, one at a time, for the HTTP
// threads that wait on them. A sweep's rows take MBs while they are built: built always
// on this thread they reuse its memory, where on each HTTP thread they would each keep
// their own, and the dashboard uses about one core of the machine it shares with a
// coordinator or workers. (A reply that streams is written out by its HTTP thread.)
#pragma once

#include <deque>
#include <functional>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "client/dashboard/api.h"

namespace tells::dashboard {

class Executor {
 public:
  Executor();
  ~Executor();  // finishes the queued work, then stops
  // Runs `work` on the executor's thread and returns its reply. Thread-safe.
  Reply Run(std::function<Reply()> work);

 private:
  void Loop();

  absl::Mutex mu_;
  std::deque<std::function<void()>> queue_ ABSL_GUARDED_BY(mu_);
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::thread thread_;  // last: starts once the rest is there
};

}  // namespace tells::dashboard
