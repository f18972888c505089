#include "client/dashboard/executor.h"

#include <future>

namespace tells::dashboard {

Executor::Executor() : thread_([this] { Loop(); }) {}

Executor::~Executor() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  wake_.notify_all();
  thread_.join();
}

Reply Executor::Run(std::function<Reply()> work) {
  std::packaged_task<Reply()> task(std::move(work));
  std::future<Reply> reply = task.get_future();
  {
    std::lock_guard lock(mu_);
    queue_.emplace_back([&task] { task(); });
  }
  wake_.notify_one();
  return reply.get();
}

void Executor::Loop() {
  for (;;) {
    std::function<void()> next;
    {
      std::unique_lock lock(mu_);
      wake_.wait(lock, [this] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;
      next = std::move(queue_.front());
      queue_.pop_front();
    }
    next();
  }
}

}  // namespace tells::dashboard
