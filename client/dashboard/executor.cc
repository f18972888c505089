#include "client/dashboard/executor.h"

#include <future>

namespace tells::dashboard {

Executor::Executor() : thread_([this] { Loop(); }) {}

Executor::~Executor() {
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
  }
  thread_.join();
}

Reply Executor::Run(std::function<Reply()> work) {
  std::packaged_task<Reply()> task(std::move(work));
  std::future<Reply> reply = task.get_future();
  {
    absl::MutexLock lock(&mu_);
    queue_.emplace_back([&task] { task(); });
  }
  return reply.get();
}

void Executor::Loop() {
  for (;;) {
    std::function<void()> next;
    {
      absl::MutexLock lock(&mu_);
      auto ready = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return stopping_ || !queue_.empty(); };
      mu_.Await(absl::Condition(&ready));
      if (queue_.empty()) return;
      next = std::move(queue_.front());
      queue_.pop_front();
    }
    next();
  }
}

}  // namespace tells::dashboard
