#include "worker/job_queue.h"

#include <algorithm>
#include <cmath>

namespace tells {
namespace {

constexpr int kMaxAsk = 64;  // jobs one call may lease

}  // namespace

int JobQueue::HoldLocked() const {
  int per_slot = 2;
  if (job_ms_ > 0.0) per_slot = std::clamp(static_cast<int>(std::ceil(400.0 / job_ms_)), 2, 64);
  return per_slot * slots_;
}

int JobQueue::Hold() const {
  absl::MutexLock lock(&mu_);
  return HoldLocked();
}

bool JobQueue::LowLocked() const {
  return static_cast<int>(queue_.size()) + busy_ + asking_ <= std::max(slots_, HoldLocked() / 4);
}

bool JobQueue::Low() const {
  absl::MutexLock lock(&mu_);
  return LowLocked();
}

int JobQueue::Ask() {
  absl::MutexLock lock(&mu_);
  const int want = HoldLocked() - static_cast<int>(queue_.size()) - busy_ - asking_;
  if (want <= 0 || closed_) return 0;
  const int ask = std::min(want, kMaxAsk);
  asking_ += ask;
  return ask;
}

void JobQueue::Answered(int asked) {
  absl::MutexLock lock(&mu_);
  asking_ -= asked;
}

std::vector<v1::LeasedJob> JobQueue::Add(google::protobuf::RepeatedPtrField<v1::LeasedJob>* jobs) {
  absl::MutexLock lock(&mu_);
  std::vector<v1::LeasedJob> refused;
  for (auto& job : *jobs) {
    if (closed_) {
      refused.push_back(std::move(job));
      continue;
    }
    auto held = std::make_shared<HeldJob>();
    held->lease_id = job.lease_id();
    held_[job.job_id()] = std::move(held);
    queue_.push_back(std::move(job));
  }
  return refused;
}

void JobQueue::WaitLow(absl::Duration timeout) {
  absl::MutexLock lock(&mu_);
  auto low = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return closed_ || LowLocked(); };
  mu_.AwaitWithTimeout(absl::Condition(&low), timeout);
}

std::optional<std::pair<v1::LeasedJob, std::shared_ptr<HeldJob>>> JobQueue::Take(absl::Duration timeout) {
  absl::MutexLock lock(&mu_);
  auto ready = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return closed_ || !queue_.empty(); };
  mu_.AwaitWithTimeout(absl::Condition(&ready), timeout);
  if (closed_ || queue_.empty()) return std::nullopt;
  v1::LeasedJob job = std::move(queue_.front());
  queue_.pop_front();
  ++busy_;
  std::shared_ptr<HeldJob> held = held_[job.job_id()];
  if (!held) held = held_[job.job_id()] = std::make_shared<HeldJob>();
  held->lease_id = job.lease_id();
  return std::make_pair(std::move(job), std::move(held));
}

bool JobQueue::Ran(double ms) {
  absl::MutexLock lock(&mu_);
  --busy_;
  job_ms_ = job_ms_ > 0.0 ? 0.8 * job_ms_ + 0.2 * ms : ms;
  return queue_.empty() && busy_ == 0;
}

void JobQueue::Release(int64_t job_id) {
  absl::MutexLock lock(&mu_);
  held_.erase(job_id);
}

bool JobQueue::Idle() const {
  absl::MutexLock lock(&mu_);
  return queue_.empty() && busy_ == 0;
}

void JobQueue::Cancel(int64_t job_id) {
  absl::MutexLock lock(&mu_);
  auto it = held_.find(job_id);
  if (it != held_.end()) it->second->cancel.store(true);
}

std::vector<v1::Progress> JobQueue::Held() const {
  absl::MutexLock lock(&mu_);
  std::vector<v1::Progress> out;
  out.reserve(held_.size());
  for (const auto& [id, h] : held_) {
    v1::Progress p;
    p.set_job_id(id);
    p.set_lease_id(h->lease_id);
    p.set_fraction(h->fraction.load());
    out.push_back(std::move(p));
  }
  return out;
}

std::vector<v1::LeasedJob> JobQueue::Close() {
  absl::MutexLock lock(&mu_);
  closed_ = true;
  std::vector<v1::LeasedJob> left(std::make_move_iterator(queue_.begin()),
                                  std::make_move_iterator(queue_.end()));
  queue_.clear();
  for (const auto& j : left) held_.erase(j.job_id());
  return left;
}

bool JobQueue::closed() const {
  absl::MutexLock lock(&mu_);
  return closed_;
}

}  // namespace tells
