// The commands about sweeps (commands.h): submit, list, status, watch, cancel.
#include "client/commands.h"

#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <filesystem>
#include <iostream>

#include "client/names.h"
#include "client/sweep_upload.h"
#include "client/tables.h"
#include "common/base/files.h"
#include "common/base/printable.h"
#include "common/base/secrets.h"
#include "common/base/status.h"
#include "common/base/strings.h"
#include "common/job/limits.h"

namespace tells {

namespace {

using json = nlohmann::json;

std::string Duration(double s) {
  if (s < 0) return "?";
  const auto t = static_cast<int64_t>(std::llround(s));
  if (t >= 3600) return Cat(t / 3600, "h", (t % 3600) / 60, "m");
  if (t >= 60) return Cat(t / 60, "m", t % 60, "s");
  return Cat(t, "s");
}

std::string ProgressLine(const v1::SweepSummary& s) {
  const auto& c = s.counts();
  return Cat("sweep ", s.id(), " ", Printable(s.name()), ": ", Name(s.state()), "  done ", c.done(), "/",
             c.total(), "  running ", c.leased(), "  pending ", c.pending() + c.blocked(),
             c.failed() ? Cat("  failed ", c.failed()) : "",
             c.cancelled() ? Cat("  cancelled ", c.cancelled()) : "",
             s.reused() ? Cat("  reused ", s.reused()) : "", "  ETA ",
             s.state() == v1::SWEEP_STATE_RUNNING ? Duration(s.eta_seconds()) : "0s");
}

std::string Bar(double fraction, int width) {
  const int filled = static_cast<int>(std::lround(std::clamp(fraction, 0.0, 1.0) * width));
  return Cat("[", std::string(filled, '#'), std::string(width - filled, '.'), "] ",
             static_cast<int>(std::lround(fraction * 100)), "%");
}

}  // namespace

int Submit(Connection& c, const SubmitOptions& o, std::vector<int64_t>* sweep_ids) {
  const std::string request_id = o.request_id.empty() ? RandomHex(16) : o.request_id;
  auto req = SubmitRequestFor(o.file, o.priority, request_id);
  if (!req.ok()) {
    std::cerr << "tells: " << Printable(MessageOf(req.status())) << "\n";
    return 2;
  }
  v1::SubmitReply reply;
  auto ctx = c.Context();
  const grpc::Status st = c.stub().Submit(ctx.get(), *req, &reply);
  if (!st.ok()) {
    const int rc = ReportError("submit", st);
    if (st.error_code() == grpc::StatusCode::UNAVAILABLE ||
        st.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
      std::cerr << "tells: to retry without submitting twice: tells submit " << o.file << " --request-id "
                << request_id << "\n";
    }
    return rc;
  }
  std::vector<int64_t> ids;
  for (const auto& s : reply.sweeps()) {
    std::cout << "sweep " << s.id() << " '" << Printable(s.name()) << "': " << s.counts().total() << " jobs";
    if (s.reused()) std::cout << " (" << s.reused() << " reused from earlier results)";
    if (reply.retry()) std::cout << " (submitted before with this request id)";
    std::cout << "\n";
    ids.push_back(s.id());
  }
  if (sweep_ids != nullptr) *sweep_ids = ids;
  if (o.wait) {
    int rc = 0;
    for (int64_t id : ids) rc = std::max(rc, Watch(c, std::to_string(id)));
    return rc;
  }
  return 0;
}

int List(Connection& c) {
  v1::ListReply reply;
  auto ctx = c.Context();
  const grpc::Status st = c.stub().List(ctx.get(), v1::ListRequest(), &reply);
  if (!st.ok()) return ReportError("list", st);
  std::vector<std::vector<std::string>> rows;
  for (const auto& s : reply.sweeps()) {
    rows.push_back({std::to_string(s.id()), s.name(), std::string(Name(s.state())),
                    std::to_string(s.counts().done()), std::to_string(s.counts().total()),
                    std::to_string(s.priority()),
                    Cat(static_cast<int>(std::lround(100 * s.progress())), "%")});
  }
  PrintTable({"id", "name", "state", "done", "jobs", "priority", "progress"}, rows, std::cout);
  return 0;
}

int Status(Connection& c, const std::string& sweep) {
  v1::StatusReply reply;
  const grpc::Status st = FetchStatus(c, sweep, &reply);
  if (!st.ok()) return ReportError("status", st);
  std::cout << ProgressLine(reply.sweep()) << "\n";
  std::vector<std::vector<std::string>> rows;
  for (const auto& j : reply.jobs()) {
    if (j.state() == v1::JOB_STATE_DONE || j.state() == v1::JOB_STATE_BLOCKED)
      continue;  // the interesting ones
    rows.push_back({std::to_string(j.id()), std::string(Name(j.role())), std::string(Name(j.state())),
                    std::to_string(j.attempts()), j.worker(),
                    Cat(static_cast<int>(std::lround(100 * j.progress())), "%"), j.error()});
  }
  if (!rows.empty())
    PrintTable({"job", "role", "state", "attempts", "worker", "progress", "error"}, rows, std::cout);
  return 0;
}

int Watch(Connection& c, const std::string& sweep) {
  v1::WatchRequest req;
  *req.mutable_sweep() = ParseSweepRef(sweep);
  req.set_interval_ms(500);
  auto ctx = c.Context(7 * 24 * 3600);
  auto reader = c.stub().Watch(ctx.get(), req);
  const bool tty = isatty(STDOUT_FILENO) != 0;
  v1::SweepSummary s;
  std::string last;
  bool any = false;
  while (reader->Read(&s)) {
    any = true;
    const std::string line = ProgressLine(s);
    if (tty) {
      std::cout << "\r\033[K" << Bar(s.progress(), 30) << "  " << line << std::flush;
    } else if (line.substr(0, line.find("ETA")) != last.substr(0, last.find("ETA"))) {
      std::cout << line << "\n" << std::flush;  // plain lines, one per change
    }
    last = line;
  }
  if (tty && any) std::cout << "\n";
  const grpc::Status st = reader->Finish();
  if (!st.ok()) return ReportError("watch", st);
  return s.state() == v1::SWEEP_STATE_DONE ? 0 : 1;
}

int Cancel(Connection& c, const std::string& sweep) {
  v1::CancelReply reply;
  auto ctx = c.Context();
  const grpc::Status st = c.stub().Cancel(ctx.get(), ParseSweepRef(sweep), &reply);
  if (!st.ok()) return ReportError("cancel", st);
  std::cout << "sweep " << reply.sweep().id() << ": " << reply.cancelled() << " jobs cancelled\n";
  return 0;
}

}  // namespace tells
