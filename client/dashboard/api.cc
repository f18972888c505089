// The dashboard's JSON API (api.h): sweeps, results, jobs and workers.
#include "client/dashboard/api.h"

#include <algorithm>
#include <memory>
#include <sstream>

#include "client/commands.h"
#include "client/names.h"
#include "client/results.h"
#include "client/results_print.h"
#include "common/base/strings.h"
#include "common/job/result.h"
#include "nlohmann/json.hpp"

namespace tells::dashboard {
namespace {

using ojson = nlohmann::ordered_json;

int HttpStatus(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::NOT_FOUND:
      return 404;
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::OUT_OF_RANGE:
      return 400;
    case grpc::StatusCode::UNAUTHENTICATED:
      return 401;
    case grpc::StatusCode::PERMISSION_DENIED:
      return 403;
    case grpc::StatusCode::FAILED_PRECONDITION:
      return 409;
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return 429;
    case grpc::StatusCode::UNAVAILABLE:
      return 503;
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return 504;
    default:
      return 502;
  }
}

ojson CountsJson(const v1::Counts& c) {
  return {{"blocked", c.blocked()}, {"pending", c.pending()},     {"running", c.leased()}, {"done", c.done()},
          {"failed", c.failed()},   {"cancelled", c.cancelled()}, {"total", c.total()}};
}

ojson SweepObject(const v1::SweepSummary& s) {
  return {{"id", s.id()},
          {"name", s.name()},
          {"state", std::string(Name(s.state()))},
          {"priority", s.priority()},
          {"counts", CountsJson(s.counts())},
          {"progress", s.progress()},
          {"eta_seconds", s.state() == v1::SWEEP_STATE_RUNNING ? s.eta_seconds() : 0.0},
          {"reused", s.reused()},
          {"created_unix_ms", s.created_unix_ms()}};
}

std::string Param(const Params& params, const std::string& name, const std::string& fallback = "") {
  auto it = params.find(name);
  return it == params.end() ? fallback : it->second;
}

}  // namespace

Reply JsonReply(const ojson& j) {
  return {200, kJsonType, j.dump(-1, ' ', false, ojson::error_handler_t::replace), nullptr};
}

Reply ErrorReply(int status, const std::string& message) {
  return {status, kJsonType, ojson{{"error", message}}.dump(-1, ' ', false, ojson::error_handler_t::replace),
          nullptr};
}

Reply ErrorReply(const grpc::Status& st) {
  std::string msg = st.error_message();
  if (st.error_code() == grpc::StatusCode::UNAVAILABLE) msg = "coordinator unreachable (" + msg + ")";
  if (st.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) msg = "the coordinator did not answer in time";
  return ErrorReply(HttpStatus(st.error_code()), msg);
}

std::string SweepJson(const v1::SweepSummary& s) { return SweepObject(s).dump(); }

Reply ListSweeps(Connection& c) {
  v1::ListReply reply;
  auto ctx = c.Context();
  const grpc::Status st = c.stub().List(ctx.get(), v1::ListRequest(), &reply);
  if (!st.ok()) return ErrorReply(st);
  ojson arr = ojson::array();
  for (const auto& s : reply.sweeps()) arr.push_back(SweepObject(s));
  return JsonReply(arr);
}

Reply SweepSummary(Connection& c, const std::string& sweep) {
  const v1::SweepRef ref = ParseSweepRef(sweep);
  v1::SweepPage page;
  page.set_sweep_id(ref.sweep_id());
  page.set_name(ref.name());
  page.set_max_jobs(1);
  v1::StatusReply reply;
  auto ctx = c.Context();
  const grpc::Status st = c.stub().Status(ctx.get(), page, &reply);
  if (!st.ok()) return ErrorReply(st);
  return JsonReply(SweepObject(reply.sweep()));
}

Reply CancelSweep(Connection& c, const std::string& sweep) {
  v1::CancelReply reply;
  auto ctx = c.Context();
  const grpc::Status st = c.stub().Cancel(ctx.get(), ParseSweepRef(sweep), &reply);
  if (!st.ok()) return ErrorReply(st);
  ojson j = SweepObject(reply.sweep());
  j["cancelled_jobs"] = reply.cancelled();
  return JsonReply(j);
}

Reply SweepResults(Connection& c, const std::string& sweep, const Params& params) {
  const std::string format = Param(params, "format", "json");
  if (format != "json" && format != "csv")
    return ErrorReply(400, "format: json or csv, not '" + format + "'");
  std::vector<std::string> by = SplitList(Param(params, "group_by"));
  const bool automatic = by.size() == 1 && by[0] == "auto";
  if (!automatic && !by.empty()) {
    const std::vector<std::string> known = GroupableFields();
    for (const auto& f : by) {
      if (std::find(known.begin(), known.end(), f) == known.end())
        return ErrorReply(400, Cat("group_by: unknown field '", f, "' (known: ", Join(known, ", "), ")"));
    }
  }
  auto rows = std::make_shared<std::vector<JobResult>>();
  if (const grpc::Status st = FetchRows(c, sweep, rows.get()); !st.ok()) return ErrorReply(st);
  if (automatic) by = WithVaryingConfig(*rows, {"role", "regularizer", "beta"});
  return {200, format == "csv" ? "text/csv; charset=utf-8" : kJsonType, "",
          [rows, by, format](std::ostream& out) { PrintResults(*rows, by, format, out); }};
}

Reply JobRows(Connection& c, const std::string& sweep, int64_t job) {
  std::vector<JobResult> rows, own, bobs, observers;
  v1::SweepSummary summary;
  if (const grpc::Status st = FetchRows(c, sweep, &rows, &summary); !st.ok()) return ErrorReply(st);
  const std::string id = std::to_string(job);
  for (auto& r : rows) {
    if (r.fields[kJobColumn] == id) own.push_back(r);
    if (r.fields[kAliceJobColumn] != id) continue;
    (r.fields[kRoleColumn] == "observer" ? observers : bobs).push_back(r);
  }
  if (own.empty()) return ErrorReply(404, Cat("job ", job, " is not in sweep ", summary.id()));
  auto as_json = [](const std::vector<JobResult>& subset) {
    std::ostringstream out;
    PrintRows(subset, "json", out);
    return ojson::parse(out.str());
  };
  return JsonReply({{"sweep", SweepObject(summary)},
                    {"job", as_json(own)[0]},
                    {"bobs", as_json(bobs)},
                    {"observers", as_json(observers)}});
}

Reply JobCurves(Connection& c, int64_t job) {
  v1::JobRef ref;
  ref.set_job_id(job);
  v1::CurvesReply reply;
  auto ctx = c.Context(60);
  const grpc::Status st = c.stub().Curves(ctx.get(), ref, &reply);
  if (!st.ok()) return ErrorReply(st);
  return JsonReply(CurvesJson(reply.curves()));
}

Reply ListWorkers(Connection& c) {
  v1::WorkersReply reply;
  auto ctx = c.Context();
  const grpc::Status st = c.stub().Workers(ctx.get(), v1::WorkersRequest(), &reply);
  if (!st.ok()) return ErrorReply(st);
  ojson arr = ojson::array();
  for (const auto& w : reply.workers()) {
    arr.push_back({{"id", w.id()},
                   {"name", w.name()},
                   {"state", std::string(Name(w.state()))},
                   {"slots", w.slots()},
                   {"running", w.running()},
                   {"completed", w.completed()},
                   {"last_seen_unix_ms", w.last_seen_unix_ms()},
                   {"quarantine_reason", w.quarantine_reason()}});
  }
  return JsonReply(arr);
}

}  // namespace tells::dashboard
