// Fetching a sweep's jobs page by page (commands.h: FetchStatus, FetchResults,
// ResultsFollower).
#include <charconv>
#include <memory>

#include "absl/synchronization/notification.h"
#include "client/commands.h"
#include "common/base/strings.h"

namespace tells {

v1::SweepRef ParseSweepRef(const std::string& s) {
  v1::SweepRef ref;
  int64_t id = 0;
  auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), id);
  if (ec == std::errc() && end == s.data() + s.size() && id > 0) {
    ref.set_sweep_id(id);
  } else {
    ref.set_name(s);
  }
  return ref;
}

namespace {

constexpr int kPageJobs = 5000;

// The page of a sweep, named by id, of the jobs after `after_job`.
v1::SweepPage PageAfter(int64_t sweep_id, int64_t after_job, int max_jobs) {
  v1::SweepPage page;
  page.set_sweep_id(sweep_id);
  page.set_after_job(after_job);
  page.set_max_jobs(max_jobs);
  return page;
}

// Pages through Status or Results from `page` on: asks for the jobs after the last one it
// has until the coordinator says none follow. The first page may name the sweep; the
// rest name it by id.
template <class Reply, class Call>
grpc::Status FetchPages(Connection& c, v1::SweepPage page, Reply* all, int timeout_s, Call call) {
  all->Clear();
  while (true) {
    Reply one;
    auto ctx = c.Context(timeout_s);
    grpc::Status st = call(ctx.get(), page, &one);
    if (!st.ok()) return st;
    const bool last = !one.more() || one.jobs().empty();
    if (!last) {  // read before the jobs are moved out
      page = PageAfter(one.sweep().id(), one.jobs(one.jobs_size() - 1).id(), page.max_jobs());
    }
    *all->mutable_sweep() = std::move(*one.mutable_sweep());
    for (auto& j : *one.mutable_jobs()) *all->add_jobs() = std::move(j);
    if (last) return grpc::Status::OK;
  }
}

// The first page of a whole sweep, named as the user gave it.
v1::SweepPage FirstPage(const std::string& sweep) {
  const v1::SweepRef ref = ParseSweepRef(sweep);
  v1::SweepPage page;
  page.set_sweep_id(ref.sweep_id());
  page.set_name(ref.name());
  page.set_max_jobs(kPageJobs);
  return page;
}

grpc::Status FetchResultPages(Connection& c, const v1::SweepPage& first, v1::ResultsReply* all,
                              int timeout_s) {
  return FetchPages(c, first, all, timeout_s,
                    [&](grpc::ClientContext* ctx, const v1::SweepPage& p, v1::ResultsReply* r) {
                      return c.stub().Results(ctx, p, r);
                    });
}

// One page of Results asked for with gRPC's callback API, to be waited for.
struct PageCall {
  std::unique_ptr<grpc::ClientContext> ctx;
  v1::SweepPage page;
  v1::ResultsReply reply;
  grpc::Status status;
  absl::Notification done;
};

std::unique_ptr<PageCall> StartPage(Connection& c, v1::SweepPage page, int timeout_s) {
  auto call = std::make_unique<PageCall>();
  call->ctx = c.Context(timeout_s);
  call->page = std::move(page);
  PageCall* p = call.get();
  c.stub().async()->Results(p->ctx.get(), &p->page, &p->reply, [p](grpc::Status st) {
    p->status = std::move(st);
    p->done.Notify();
  });
  return call;
}

bool Finished(v1::JobState s) {
  return s == v1::JOB_STATE_DONE || s == v1::JOB_STATE_FAILED || s == v1::JOB_STATE_CANCELLED;
}

}  // namespace

grpc::Status FetchStatus(Connection& c, const std::string& sweep, v1::StatusReply* all, int timeout_s) {
  return FetchPages(c, FirstPage(sweep), all, timeout_s,
                    [&](grpc::ClientContext* ctx, const v1::SweepPage& p, v1::StatusReply* r) {
                      return c.stub().Status(ctx, p, r);
                    });
}

grpc::Status FetchResults(Connection& c, const std::string& sweep, v1::ResultsReply* all, int timeout_s) {
  return FetchResultPages(c, FirstPage(sweep), all, timeout_s);
}

grpc::Status FetchRows(Connection& c, const std::string& sweep, std::vector<JobResult>* rows,
                       v1::SweepSummary* summary, int timeout_s, int page_jobs) {
  v1::SweepPage first = FirstPage(sweep);
  first.set_max_jobs(page_jobs);
  RowBuilder builder;
  std::unique_ptr<PageCall> call = StartPage(c, std::move(first), timeout_s);
  while (true) {
    call->done.WaitForNotification();
    if (!call->status.ok()) return call->status;
    const v1::ResultsReply& reply = call->reply;
    std::unique_ptr<PageCall> next;  // asked for before this page's rows are built
    if (reply.more() && !reply.jobs().empty()) {
      next = StartPage(c, PageAfter(reply.sweep().id(), reply.jobs(reply.jobs_size() - 1).id(), page_jobs),
                       timeout_s);
    }
    for (const auto& j : reply.jobs()) builder.Add(j);
    if (summary != nullptr) *summary = reply.sweep();
    if (next == nullptr) break;
    call = std::move(next);
  }
  *rows = builder.Take();
  return grpc::Status::OK;
}

grpc::Status FetchJob(Connection& c, const std::string& sweep, int64_t job, v1::JobSummary* out) {
  // The page of the one job after job - 1: the job itself, if the sweep has it.
  v1::SweepPage page = FirstPage(sweep);
  page.set_after_job(job - 1);
  page.set_max_jobs(1);
  v1::ResultsReply reply;
  auto ctx = c.Context(30);
  if (grpc::Status st = c.stub().Results(ctx.get(), page, &reply); !st.ok()) return st;
  if (reply.jobs().empty() || reply.jobs(0).id() != job) {
    return grpc::Status(grpc::StatusCode::NOT_FOUND,
                        Cat("job ", job, " is not in sweep ", reply.sweep().id()));
  }
  *out = std::move(*reply.mutable_jobs(0));
  return grpc::Status::OK;
}

grpc::Status ResultsFollower::CatchUp(int max_pages) {
  int finished = 0;
  for (int i = 0; i < max_pages; ++i) {
    v1::ResultsReply one;
    auto ctx = c_.Context(30);
    grpc::Status st = c_.stub().Results(ctx.get(), PageAfter(sweep_id_, after_, page_), &one);
    if (!st.ok()) return st;
    bool waiting = false;
    for (const auto& j : one.jobs()) {
      if (!Finished(j.state())) {  // and the jobs after it wait too
        waiting = true;
        break;
      }
      after_ = j.id();
      held_.Add(j);
      ++finished;
    }
    if (waiting || !one.more()) break;
  }
  // The next page: about as many jobs as finished since this call's (few rows are read
  // only to be found unfinished).
  page_ = std::clamp(finished + finished / 4 + 16, 16, kPageJobs);
  return grpc::Status::OK;
}

grpc::Status ResultsFollower::Finish(std::vector<JobResult>* rows) {
  v1::ResultsReply rest;
  grpc::Status st = FetchResultPages(c_, PageAfter(sweep_id_, after_, kPageJobs), &rest, 120);
  if (!st.ok()) return st;
  for (const auto& j : rest.jobs()) held_.Add(j);
  *rows = held_.Take();
  after_ = 0;
  return grpc::Status::OK;
}

}  // namespace tells
