#include "worker/delivery.h"

#include <algorithm>

#include "common/base/process.h"
#include "common/base/strings.h"
#include "worker/worker_log.h"

namespace tells {
namespace {

// Not recorded, but not refused either: the coordinator is away, overloaded, could not
// write (disk full) or predates CompleteBatch, or we were not let in.
bool KeepFor(grpc::StatusCode code) {
  return code == grpc::StatusCode::UNAVAILABLE || code == grpc::StatusCode::DEADLINE_EXCEEDED ||
         code == grpc::StatusCode::RESOURCE_EXHAUSTED || code == grpc::StatusCode::UNKNOWN ||
         code == grpc::StatusCode::UNIMPLEMENTED || code == grpc::StatusCode::UNAUTHENTICATED ||
         code == grpc::StatusCode::PERMISSION_DENIED;
}

// Moves up to kBatch results (and kBatchBytes) from the front of `from` into `to`.
template <class Source>
void Fill(Source& from, std::vector<Outgoing>* to) {
  size_t bytes = 0;
  while (!from.empty() && to->size() < kBatch && bytes < kBatchBytes) {
    bytes += from.front().result.ByteSizeLong();
    to->push_back(std::move(from.front()));
    from.pop_front();
  }
}

}  // namespace

void Delivery::Post(v1::CompletedJob result) {
  absl::MutexLock lock(&mu_);
  delivering_.emplace(result.job_id(), result.lease_id());
  outbox_.push_back(Outgoing{std::move(result), {}, clock_->Now()});
}

void Delivery::Wake() {
  absl::MutexLock lock(&mu_);
  wake_ = true;
}

void Delivery::Stop() {
  absl::MutexLock lock(&mu_);
  stop_ = true;
}

std::vector<int64_t> Delivery::Delivering() const {
  absl::MutexLock lock(&mu_);
  std::vector<int64_t> out;
  for (const auto& [job, lease] : delivering_) {
    if (out.empty() || out.back() != job) out.push_back(job);  // a job with two results is listed once
  }
  return out;
}

int64_t Delivery::calls() const {
  absl::MutexLock lock(&mu_);
  return calls_;
}

std::vector<Outgoing> Delivery::TakeDue(SteadyTime now) {
  absl::MutexLock lock(&mu_);
  std::vector<Outgoing> batch;
  if (outbox_.empty()) return batch;
  const bool due = stop_ || outbox_.size() >= kBatch || now >= outbox_.front().finished + kGather || idle_();
  if (due) Fill(outbox_, &batch);
  return batch;
}

bool Delivery::SpoolDue(SteadyTime now) const {
  absl::MutexLock lock(&mu_);
  return spool_dirty_ && now >= next_spool_try_;
}

void Delivery::Run() {
  NameThisThread("tells-delivery");
  // A previous run's results go first, before this run's jobs finish.
  if (SpoolDue(clock_->Now())) DeliverSpool();
  while (true) {
    {
      absl::MutexLock lock(&mu_);
      // Woken by a result, a change of `idle` or Stop; a pass over the spool may be due anyway.
      auto any = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return stop_ || wake_ || !outbox_.empty(); };
      mu_.AwaitWithTimeout(absl::Condition(&any), absl::Seconds(2));
      if (!outbox_.empty()) {
        // The first result gathers company until it is due.
        const SteadyTime due = outbox_.front().finished + kGather;
        auto full = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
          return stop_ || wake_ || outbox_.size() >= kBatch;
        };
        while (!stop_ && outbox_.size() < kBatch && clock_->Now() < due && !idle_()) {
          wake_ = false;
          mu_.AwaitWithTimeout(absl::Condition(&full), absl::FromChrono(due - clock_->Now()));
        }
      } else if (stop_) {
        return;
      }
      wake_ = false;
    }
    int64_t not_recorded = 0;
    {
      absl::MutexLock lock(&mu_);
      not_recorded = not_recorded_;
    }
    std::vector<Outgoing> batch = TakeDue(clock_->Now());
    const bool reached = batch.empty() || Send(&batch, /*lease=*/true);
    {
      // New results all recorded: the coordinator records again, the spool need not wait.
      absl::MutexLock lock(&mu_);
      if (reached && !batch.empty() && not_recorded_ == not_recorded) next_spool_try_ = {};
    }
    if (reached && SpoolDue(clock_->Now())) DeliverSpool();
  }
}

bool Delivery::Send(std::vector<Outgoing>* batch, bool lease) {
  google::protobuf::RepeatedPtrField<v1::CompletedJob> results;
  for (auto& o : *batch) results.Add()->Swap(&o.result);  // lent to the call, taken back below
  const ResultSender::Reply reply = sender_->Send(&results, lease);
  for (size_t i = 0; i < batch->size(); ++i) (*batch)[i].result.Swap(results.Mutable(static_cast<int>(i)));
  if (reply.status.ok()) {
    absl::MutexLock lock(&mu_);
    ++calls_;
  }
  if (!reply.status.ok() || reply.outcomes.size() != batch->size()) {
    const grpc::StatusCode code = reply.status.ok() ? grpc::StatusCode::UNKNOWN : reply.status.error_code();
    if (!KeepFor(code)) {
      Log(Cat(batch->size(), " results refused (", reply.status.error_message(), "); dropped"));
      for (auto& o : *batch) Settle(o);
      return true;
    }
    Log(Cat("delivery of ", batch->size(), " results failed (", reply.status.error_message(), "); kept in ",
            spool_->dir().string()));
    for (auto& o : *batch) Keep(std::move(o));
    const bool reached = code != grpc::StatusCode::UNAVAILABLE && code != grpc::StatusCode::DEADLINE_EXCEEDED;
    if (reached) {
      absl::MutexLock lock(&mu_);
      not_recorded_ += static_cast<int64_t>(batch->size());
    }
    return reached;
  }
  std::string lines;  // a line per result, written together
  for (size_t i = 0; i < batch->size(); ++i) Settle((*batch)[i], reply.outcomes[i], &lines);
  WriteLog(lines);
  return true;
}

void Delivery::Settle(Outgoing& o, const v1::CompleteOutcome& outcome, std::string* lines) {
  const auto code = static_cast<grpc::StatusCode>(outcome.code());
  const int64_t job = o.result.job_id();
  if (code == grpc::StatusCode::OK) {
    *lines +=
        LogLine(Cat("job ", job, outcome.accepted() ? " delivered" : " was already done: result dropped"));
    Settle(o);
  } else if (KeepFor(code)) {
    *lines += LogLine(Cat("job ", job, ": result not recorded (", outcome.error(), "); kept"));
    {
      absl::MutexLock lock(&mu_);
      ++not_recorded_;
    }
    Keep(std::move(o));
  } else {
    *lines += LogLine(Cat("job ", job, ": result refused (", outcome.error(), "); dropped"));
    Settle(o);
  }
}

void Delivery::Keep(Outgoing o) {
  if (o.file.empty()) {
    auto file = spool_->Keep(o.result);
    if (!file.ok()) {
      Log(Cat(file.status().message(), "; keeping the result in memory"));
      absl::MutexLock lock(&mu_);
      stranded_.push_back(std::move(o));
      spool_dirty_ = true;
      return;
    }
    o.file = *file;
  }
  absl::MutexLock lock(&mu_);
  spool_dirty_ = true;
}

void Delivery::Settle(const Outgoing& o) {
  {
    absl::MutexLock lock(&mu_);
    delivering_.erase({o.result.job_id(), o.result.lease_id()});
  }
  if (!o.file.empty()) spool_->Remove(o.file);
}

bool Delivery::ReadSpooled(const std::filesystem::path& file, Outgoing* o) {
  auto read = spool_->Read(file);
  if (read.ok()) {
    o->result = *std::move(read);
    o->file = file;
    return true;
  }
  if (read.status().code() == absl::StatusCode::kNotFound) return false;
  Log(Cat("dropping unreadable spool file ", file.string()));
  spool_->Remove(file);
  // Its result (named in the file's name) is no longer on its way: the heartbeats stop
  // listing its job, and the coordinator runs it again.
  if (const auto ids = Spool::IdsOf(file)) {
    absl::MutexLock lock(&mu_);
    delivering_.erase(*ids);
  }
  return false;
}

void Delivery::DeliverSpool() {
  std::deque<Outgoing> pending;
  int64_t not_recorded = 0;
  {
    absl::MutexLock lock(&mu_);
    spool_dirty_ = false;
    not_recorded = not_recorded_;
    for (auto& o : stranded_) pending.push_back(std::move(o));
    stranded_.clear();
  }
  std::deque<std::filesystem::path> files;
  for (auto& f : spool_->List()) files.push_back(std::move(f));
  while (!pending.empty() || !files.empty()) {
    std::vector<Outgoing> batch;
    Fill(pending, &batch);
    while (batch.size() < kBatch && !files.empty()) {
      Outgoing o;
      if (ReadSpooled(files.front(), &o)) batch.push_back(std::move(o));
      files.pop_front();
    }
    if (batch.empty()) continue;
    if (!Send(&batch, /*lease=*/false)) {  // away: all of it waits for the next try
      absl::MutexLock lock(&mu_);
      spool_dirty_ = true;
      for (auto& o : pending) stranded_.push_back(std::move(o));
      return;
    }
  }
  // A coordinator that is there but does not record results (its disk is full, say) is
  // not sent the whole spool again with every new result: the next pass waits 1 s, then
  // 2, 4, up to 16 s while the refusals go on, and none once one passes clean.
  absl::MutexLock lock(&mu_);
  if (not_recorded_ > not_recorded) {
    spool_pause_ms_ = std::clamp(2 * spool_pause_ms_, 1000, 16000);
    next_spool_try_ = clock_->Now() + std::chrono::milliseconds(spool_pause_ms_);
  } else {
    spool_pause_ms_ = 0;
    next_spool_try_ = SteadyTime{};
  }
}

}  // namespace tells
