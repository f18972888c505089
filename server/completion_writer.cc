#include "server/completion_writer.h"

#include <spdlog/spdlog.h>

#include <algorithm>

#include "common/base/process.h"
#include "server/log_sink.h"
#include "server/rpc_util.h"

namespace tells {
namespace {

// How long a group may gather, and how many completions end the wait sooner.
constexpr absl::Duration kGatherFor = absl::Milliseconds(20);
constexpr size_t kGroupSize = 32;

}  // namespace

CompletionWriter::CompletionWriter(Scheduler* scheduler, std::function<void()> on_written)
    : scheduler_(scheduler), on_written_(std::move(on_written)), thread_([this] { Loop(); }) {}

CompletionWriter::~CompletionWriter() { Stop(); }

void CompletionWriter::Stop() {
  {
    absl::MutexLock lock(&mu_);
    if (stop_) return;
    stop_ = true;
  }
  if (thread_.joinable()) thread_.join();
}

void CompletionWriter::Add(grpc::ServerUnaryReactor* reactor, Completion completion,
                           v1::CompleteReply* reply) {
  Item item{reactor, reply, nullptr, {}, {}, {completion.job_id}, completion.worker_id, nullptr, 0};
  item.completions.push_back(std::move(completion));
  Enqueue(std::move(item));
}

void CompletionWriter::AddBatch(grpc::CallbackServerContext* ctx, grpc::ServerUnaryReactor* reactor,
                                std::vector<Completion> completions, std::vector<int> slots,
                                int lease_max_jobs, v1::CompleteBatchReply* reply) {
  Item item{reactor, nullptr, reply, std::move(completions), std::move(slots), {}, {}, ctx, lease_max_jobs};
  item.job_ids.reserve(item.completions.size());
  for (const auto& c : item.completions) item.job_ids.push_back(c.job_id);
  if (!item.completions.empty()) item.worker_id = item.completions.front().worker_id;
  Enqueue(std::move(item));
}

void CompletionWriter::Enqueue(Item item) {
  {
    absl::MutexLock lock(&mu_);
    if (!stop_) {
      queued_ += item.completions.size();
      queue_.push_back(std::move(item));
      return;
    }
  }
  std::vector<Item> one;
  one.push_back(std::move(item));
  Write(std::move(one));
}

void CompletionWriter::Loop() {
  NameThisThread("tells-writer");
  mu_.Lock();
  while (true) {
    auto work = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return stop_ || !queue_.empty(); };
    mu_.Await(absl::Condition(&work));
    if (queue_.empty() && stop_) break;
    // Let a group gather for a moment: workers deliver results on their own thread while
    // the next job runs, so a few milliseconds here cost no one anything, and one commit
    // of many results is far cheaper than many commits. But no longer than until every
    // job still out is in the group: the last results of a sweep, or a lone one, are
    // written at once.
    mu_.Unlock();
    const size_t enough = std::min(kGroupSize, scheduler_->LeasedJobs());  // the queued ones among them
    mu_.Lock();
    auto gathered = [this, enough]()
                        ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return stop_ || queued_ >= enough; };
    mu_.AwaitWithTimeout(absl::Condition(&gathered), kGatherFor);
    std::vector<Item> items;
    items.swap(queue_);
    queued_ = 0;
    mu_.Unlock();
    Write(std::move(items));
    mu_.Lock();
  }
  mu_.Unlock();
}

void CompletionWriter::Write(std::vector<Item> items) {
  LogGroup lines;  // a line per result, written together once the group is answered
  std::vector<Completion> group;
  for (auto& item : items) {
    for (auto& c : item.completions) group.push_back(std::move(c));
  }
  const size_t n = group.size();
  std::vector<absl::StatusOr<bool>> outcomes;
  try {
    outcomes = scheduler_->CompleteGroup(std::move(group));
  } catch (const std::exception& e) {
    // A bug must not take the coordinator down; the calls fail and the state is unchanged.
    spdlog::error("internal error: {}", e.what());
    outcomes.assign(n, absl::InternalError(Cat("internal error: ", e.what())));
  }
  for (const std::string& line : scheduler_->TakeVerifyEvents()) spdlog::info("{}", line);
  size_t next = 0;
  for (const Item& item : items) {
    const grpc::Status call_status = Answer(item, &outcomes[next]);
    next += item.job_ids.size();
    LeaseWith(item);
    item.reactor->Finish(call_status);
  }
  if (on_written_) on_written_();
}

grpc::Status CompletionWriter::Answer(const Item& item, const absl::StatusOr<bool>* outcomes) {
  grpc::Status call_status = grpc::Status::OK;
  for (size_t k = 0; k < item.job_ids.size(); ++k) {
    const int64_t job_id = item.job_ids[k];
    const auto& outcome = outcomes[k];
    if (!outcome.ok()) {
      spdlog::warn("completion of job {} from {} refused: {}", job_id, item.worker_id,
                   std::string(outcome.status().message()));
    } else if (*outcome) {
      spdlog::info("job {} done by {}", job_id, item.worker_id);
    } else {
      spdlog::info("job {}: duplicate completion from {} dropped", job_id, item.worker_id);
    }
    if (item.batch != nullptr) {
      auto* o = item.batch->mutable_outcomes(item.slots[k]);
      if (outcome.ok()) {
        o->set_accepted(*outcome);
      } else {
        o->set_code(static_cast<int32_t>(outcome.status().code()));
        o->set_error(std::string(outcome.status().message()));
      }
    } else if (outcome.ok()) {
      item.reply->set_accepted(*outcome);
    } else {
      call_status = ToGrpc(outcome.status());
    }
  }
  return call_status;
}

void CompletionWriter::LeaseWith(const Item& item) {
  // Leases asked for with the results go out only once the results are recorded (a Bob
  // of one of these Alices may be among them). A call given up on leases nothing.
  if (item.batch == nullptr || item.lease_max_jobs <= 0 || item.ctx->IsCancelled()) return;
  try {
    auto leases = scheduler_->TryLease(item.worker_id, item.lease_max_jobs);
    if (leases.ok()) {
      AddLeases(*leases, item.worker_id, item.batch->mutable_jobs());
    } else {
      spdlog::warn("leasing to {} with its results: {}", item.worker_id,
                   std::string(leases.status().message()));
    }
  } catch (const std::exception& e) {  // the results are recorded; the worker leases again
    spdlog::error("internal error: {}", e.what());
  }
}

}  // namespace tells
