#include "client/commands.h"

#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <set>
#include <sstream>

#include "client/names.h"
#include "client/results_print.h"
#include "client/tables.h"
#include "common/base/files.h"
#include "common/base/strings.h"
#include "common/job/result.h"
#include "nlohmann/json.hpp"

namespace tells {
namespace {
// Files are read no further than the coordinator would take them.
constexpr size_t kMaxSweepFileBytes = size_t{1} << 20;
constexpr size_t kMaxMapFileBytes = size_t{1} << 20;
}  // namespace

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
  return Cat("sweep ", s.id(), " ", s.name(), ": ", Name(s.state()), "  done ", c.done(), "/", c.total(),
             "  running ", c.leased(), "  pending ", c.pending() + c.blocked(),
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
      page.set_sweep_id(one.sweep().id());
      page.clear_name();
      page.set_after_job(one.jobs(one.jobs_size() - 1).id());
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

grpc::Status ResultsFollower::CatchUp(int max_pages) {
  int finished = 0;
  for (int i = 0; i < max_pages; ++i) {
    v1::SweepPage page;
    page.set_sweep_id(sweep_id_);
    page.set_after_job(after_);
    page.set_max_jobs(page_);
    v1::ResultsReply one;
    auto ctx = c_.Context(30);
    grpc::Status st = c_.stub().Results(ctx.get(), page, &one);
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
  v1::SweepPage page;
  page.set_sweep_id(sweep_id_);
  page.set_after_job(after_);
  page.set_max_jobs(kPageJobs);
  v1::ResultsReply rest;
  grpc::Status st = FetchResultPages(c_, page, &rest, 120);
  if (!st.ok()) return st;
  for (const auto& j : rest.jobs()) held_.Add(j);
  *rows = held_.Take();
  after_ = 0;
  return grpc::Status::OK;
}

std::vector<std::string> SplitDocuments(const std::string& text) {
  std::vector<std::string> docs;
  std::string current;
  int line = 0;
  std::istringstream in(text);
  std::string l;
  while (std::getline(in, l)) {
    ++line;
    if (l == "---" || l.rfind("--- ", 0) == 0) {
      if (current.find_first_not_of(" \n\t") != std::string::npos) docs.push_back(current);
      current = std::string(line, '\n');  // the next document starts on the next line
      continue;
    }
    current += l + "\n";
  }
  if (current.find_first_not_of(" \n\t") != std::string::npos) docs.push_back(current);
  return docs;
}

int Submit(Connection& c, const SubmitOptions& o, std::vector<int64_t>* sweep_ids) {
  auto read = ReadFile(o.file, kMaxSweepFileBytes);
  if (!read.ok()) {
    std::cerr << "tells: " << read.status().message() << "\n";
    return 2;
  }
  const std::string text = *std::move(read);
  std::vector<int64_t> ids;
  for (const std::string& doc : SplitDocuments(text)) {
    v1::SubmitRequest req;
    req.set_sweep_yaml(doc);
    req.set_source(o.file);
    req.set_priority(o.priority);
    // A map file named by `game:` travels with the sweep (paths are relative to the sweep file).
    try {
      const YAML::Node root = YAML::Load(doc);
      if (root.IsMap() && root["game"] && root["game"].IsScalar()) {
        const std::string game = root["game"].Scalar();
        if (game != "nav5x5" && game != "keydoor") {
          std::filesystem::path p(game);
          if (p.is_relative()) p = std::filesystem::path(o.file).parent_path() / p;
          auto map = ReadFile(p, kMaxMapFileBytes);
          if (map.ok()) (*req.mutable_files())[game] = *std::move(map);
        }
      }
    } catch (const YAML::Exception&) {
      // The coordinator reports syntax errors with their position.
    }
    v1::SubmitReply reply;
    auto ctx = c.Context();
    const grpc::Status st = c.stub().Submit(ctx.get(), req, &reply);
    if (!st.ok()) return ReportError("submit", st);
    const auto& s = reply.sweep();
    std::cout << "sweep " << s.id() << " '" << s.name() << "': " << s.counts().total() << " jobs";
    if (s.reused()) std::cout << " (" << s.reused() << " reused from earlier results)";
    std::cout << "\n";
    ids.push_back(s.id());
  }
  if (ids.empty()) {
    std::cerr << "tells: " << o.file << ": no sweep in the file\n";
    return 2;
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

int Results(Connection& c, const std::string& sweep, const std::vector<std::string>& group_by,
            const std::string& format) {
  if (!CheckGroupBy(group_by)) return 2;
  v1::ResultsReply reply;
  const grpc::Status st = FetchResults(c, sweep, &reply);
  if (!st.ok()) return ReportError("results", st);
  PrintResults(BuildRows(reply), group_by, format, std::cout);
  return 0;
}

int PrintCurves(Connection& c, int64_t job, const std::string& format) {
  v1::JobRef ref;
  ref.set_job_id(job);
  v1::CurvesReply reply;
  auto ctx = c.Context(60);
  const grpc::Status st = c.stub().Curves(ctx.get(), ref, &reply);
  if (!st.ok()) return ReportError("curves", st);
  const nlohmann::ordered_json curves = CurvesJson(reply.curves());
  if (format == "json") {
    std::cout << curves.dump() << "\n";
    return 0;
  }
  std::vector<std::string> names;
  size_t n = 0;
  for (const auto& [k, v] : curves.items()) {
    names.push_back(k);
    n = std::max(n, v.size());
  }
  std::cout << Join(names, ",") << "\n";
  for (size_t i = 0; i < n; ++i) {
    for (size_t k = 0; k < names.size(); ++k) {
      const auto& v = curves[names[k]];
      std::cout << (k ? "," : "") << (i < v.size() ? FormatNumber(v[i].get<double>(), kCsvDigits) : "");
    }
    std::cout << "\n";
  }
  return 0;
}

int PrintPolicy(Connection& c, int64_t job, const std::string& format) {
  v1::JobRef ref;
  ref.set_job_id(job);
  v1::PolicyReply reply;
  auto ctx = c.Context(60);
  const grpc::Status st = c.stub().Policy(ctx.get(), ref, &reply);
  if (!st.ok()) return ReportError("policy", st);
  nlohmann::ordered_json p = PolicyJson(reply.policy());
  if (format == "json") {
    p["job"] = reply.job_id();
    std::cout << p.dump() << "\n";
    return 0;
  }
  // Text: the most likely action per cell, one grid per goal (and holding).
  const int w = p["width"], h = p["height"], holdings = p["holdings"];
  static const char* arrows[] = {"^", ">", "v", "<", "o"};
  const auto& pi = p["pi"];
  std::set<int> goals;
  for (const auto& g : p["goals"]) goals.insert(g.get<int>());
  for (size_t g = 0; g < pi.size(); ++g) {
    for (int hold = 0; hold < holdings; ++hold) {
      std::cout << "goal " << g << (holdings > 1 ? Cat(", holding ", hold) : "") << ":\n";
      for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
          const int cell = y * w + x;
          const auto& row = pi[g][hold * w * h + cell];
          int best = 0;
          for (int a = 1; a < 5; ++a) {
            if (row[a].get<double>() > row[best].get<double>()) best = a;
          }
          std::cout << (goals.contains(cell) ? "G" : arrows[best]) << (x + 1 < w ? " " : "\n");
        }
      }
    }
  }
  return 0;
}

int Workers(Connection& c, bool all, int limit) {
  v1::WorkersReply reply;
  v1::WorkersRequest req;
  req.set_all(all);
  req.set_limit(limit);
  auto ctx = c.Context();
  const grpc::Status st = c.stub().Workers(ctx.get(), req, &reply);
  if (!st.ok()) return ReportError("workers", st);
  std::vector<std::vector<std::string>> rows;
  for (const auto& w : reply.workers()) {
    rows.push_back({w.id(), std::string(Name(w.state())), std::to_string(w.slots()),
                    std::to_string(w.running()), std::to_string(w.completed())});
  }
  PrintTable({"worker", "state", "slots", "running", "completed"}, rows, std::cout);
  if (reply.forgotten_left_out() > 0) {
    std::cerr << "tells: workers: " << reply.forgotten_left_out()
              << " forgotten workers registered earlier are not listed (--limit N lists more)\n";
  }
  return 0;
}

int Export(Connection& c, const std::string& out) {
  auto ctx = c.Context(3600);
  auto reader = c.stub().Export(ctx.get(), v1::ExportRequest());
  const std::string tmp = out + ".tmp";
  std::ofstream file(tmp, std::ios::binary | std::ios::trunc);
  if (!file) {
    std::cerr << "tells: export: cannot write " << tmp << "\n";
    return 1;
  }
  v1::ExportChunk chunk;
  int64_t bytes = 0;
  while (reader->Read(&chunk)) {
    file.write(chunk.data().data(), static_cast<std::streamsize>(chunk.data().size()));
    bytes += static_cast<int64_t>(chunk.data().size());
  }
  file.close();
  const grpc::Status st = reader->Finish();
  if (!st.ok() || !file) {
    std::filesystem::remove(tmp);
    return st.ok() ? 1 : ReportError("export", st);
  }
  std::filesystem::rename(tmp, out);
  std::cout << "exported " << bytes << " bytes to " << out << "\n";
  return 0;
}

}  // namespace tells
