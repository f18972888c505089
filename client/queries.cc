// The commands that read what sweeps produced (commands.h): results, curves, policy,
// workers, export.
#include <fstream>
#include <iostream>
#include <set>

#include "client/commands.h"
#include "client/names.h"
#include "client/results_print.h"
#include "client/tables.h"
#include "common/base/printable.h"
#include "common/base/strings.h"
#include "common/job/result.h"
#include "nlohmann/json.hpp"

namespace tells {

using json = nlohmann::json;

int Results(Connection& c, const std::string& sweep, const std::vector<std::string>& group_by,
            const std::string& format) {
  if (!CheckGroupBy(group_by)) return 2;
  std::vector<JobResult> rows;
  const grpc::Status st = FetchRows(c, sweep, &rows);
  if (!st.ok()) return ReportError("results", st);
  PrintResults(rows, group_by, format, std::cout);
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

int ClearQuarantine(Connection& c, const std::string& worker_id) {
  v1::WorkerRef req;
  req.set_worker_id(worker_id);
  v1::WorkerInfo reply;
  auto ctx = c.Context();
  const grpc::Status st = c.stub().ClearQuarantine(ctx.get(), req, &reply);
  if (!st.ok()) return ReportError("workers --clear", st);
  std::cout << "worker " << Printable(reply.id()) << " may be leased jobs again\n";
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
  bool quarantined = false;
  for (const auto& w : reply.workers()) {
    rows.push_back({w.id(), std::string(Name(w.state())), std::to_string(w.slots()),
                    std::to_string(w.running()), std::to_string(w.completed()), w.quarantine_reason()});
    quarantined = quarantined || !w.quarantine_reason().empty();
  }
  std::vector<std::string> header = {"worker", "state", "slots", "running", "completed"};
  if (quarantined) {
    header.emplace_back("why");
  } else {
    for (auto& r : rows) r.pop_back();
  }
  PrintTable(header, rows, std::cout);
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
