// The `tells` commands. Each returns the process exit code: 0 ok, 1 failed, 2 bad input.
#pragma once

#include <string>
#include <vector>

#include "client/connection.h"
#include "client/results.h"

namespace tells {

struct SubmitOptions {
  std::string file;
  int priority = 0;
  bool wait = false;
  std::string request_id;  // empty: a new one
};
// A sweep file may hold several sweeps as YAML documents separated by `---` lines: all
// are stored, or none (line numbers in errors stay those of the file).
int Submit(Connection& c, const SubmitOptions& o, std::vector<int64_t>* sweep_ids = nullptr);
int List(Connection& c);
int Status(Connection& c, const std::string& sweep);
// Streams progress until the sweep ends; exit 0 if it is done, 1 if failed or cancelled.
int Watch(Connection& c, const std::string& sweep);
int Cancel(Connection& c, const std::string& sweep);
int Results(Connection& c, const std::string& sweep, const std::vector<std::string>& group_by,
            const std::string& format);
int PrintCurves(Connection& c, int64_t job, const std::string& format);
int PrintPolicy(Connection& c, int64_t job, const std::string& format);
// all: also the `limit` most recently registered forgotten ones (0: the coordinator's 1,000).
int Workers(Connection& c, bool all, int limit = 0);
// Lets a quarantined worker be leased jobs again (an admin token's call).
int ClearQuarantine(Connection& c, const std::string& worker_id);
int Export(Connection& c, const std::string& out);

// "12" -> id 12; anything else is a sweep name.
v1::SweepRef ParseSweepRef(const std::string& s);

// Every job of a sweep, asked for page by page (a page is at most 10,000 jobs; the largest
// sweeps reach 100,000) and gathered into one reply. `timeout_s` is per page.
grpc::Status FetchStatus(Connection& c, const std::string& sweep, v1::StatusReply* all, int timeout_s = 0);
grpc::Status FetchResults(Connection& c, const std::string& sweep, v1::ResultsReply* all,
                          int timeout_s = 120);
// A sweep's jobs as result rows (client/results.h) and, when asked, the sweep's summary:
// what BuildRows of FetchResults' reply gives, in pages of `page_jobs`, each page's rows
// built while the coordinator reads the next (and no page kept once its rows are).
grpc::Status FetchRows(Connection& c, const std::string& sweep, std::vector<JobResult>* rows,
                       v1::SweepSummary* summary = nullptr, int timeout_s = 120, int page_jobs = 1000);
// One job of a sweep with its metrics, asked for alone; NOT_FOUND when the sweep has no
// such job.
grpc::Status FetchJob(Connection& c, const std::string& sweep, int64_t job, v1::JobSummary* out);

// A sweep's results gathered while it runs, so that once it is over only its last jobs are
// left to ask for (`tells local` overlaps the fetch with the run). Jobs finish roughly in
// id order: each CatchUp asks for small pages of the jobs after the finished ones it
// holds, and keeps those up to the first that has not finished (a finished job's row
// does not change), as result rows: the rows are built while the sweep runs too. Finish
// fetches the rest and gives what BuildRows of FetchResults' reply would.
class ResultsFollower {
 public:
  ResultsFollower(Connection& c, int64_t sweep_id) : c_(c), sweep_id_(sweep_id) {}
  grpc::Status CatchUp(int max_pages = 4);
  grpc::Status Finish(std::vector<JobResult>* rows);
  size_t held() const { return held_.size(); }

 private:
  Connection& c_;
  int64_t sweep_id_;
  int64_t after_ = 0;  // every job up to this id has finished and is held
  int page_ = 64;      // jobs asked for per page
  RowBuilder held_;
};

}  // namespace tells
