#include "client/report.h"

#include <cstdio>
#include <filesystem>
#include <iostream>
#include <set>

#include "client/commands.h"
#include "client/report_internal.h"
#include "client/results.h"
#include "common/base/strings.h"
#include "common/job/result.h"

namespace tells {
namespace report {

namespace fs = std::filesystem;

std::string BetaLabel(double b) { return b == 0.0 ? "0" : Cat(b > 0 ? "+" : "", FormatNumber(b)); }
std::string Label(const GroupKey& k, bool with_iir) {
  return Cat(k.regularizer, " β=", BetaLabel(k.beta),
             with_iir ? (k.info_in_return ? " (info in return)" : " (local)") : "");
}
std::string Panel(const GroupKey& k, bool mixed_info_in_return) {
  return Cat(k.game, "/", k.regularizer, mixed_info_in_return && !k.info_in_return ? " (local)" : "");
}

absl::StatusOr<GamePtr> GameOf(const json& config) {
  if (!config.is_object()) return absl::InvalidArgumentError("the job's configuration is not an object");
  if (config.contains("map")) return Game::FromMap(config["map"].get<std::string>(), "map");
  return Game::Builtin(config.value("game", ""));
}

std::vector<double> PolicyTable(const json& policy) {
  std::vector<double> pi;
  for (const auto& per_goal : policy["pi"]) {
    for (const auto& row : per_goal) {
      for (const auto& p : row) pi.push_back(p.get<double>());
    }
  }
  return pi;
}

std::string Color(double beta) { return beta > 0 ? "#1f77b4" : (beta < 0 ? "#d62728" : "#7f7f7f"); }

std::vector<double> Interpolate(const std::vector<double>& x, const std::vector<double>& y,
                                const std::vector<double>& grid) {
  std::vector<double> out;
  size_t j = 0;
  for (double g : grid) {
    while (j + 1 < x.size() && x[j + 1] < g) ++j;
    if (x.empty()) {
      out.push_back(NAN);
    } else if (g <= x.front()) {
      out.push_back(y.front());
    } else if (j + 1 >= x.size()) {
      out.push_back(y.back());
    } else {
      const double t = (g - x[j]) / (x[j + 1] - x[j]);
      out.push_back(y[j] + t * (y[j + 1] - y[j]));
    }
  }
  return out;
}

std::vector<double> BinnedMean(const std::vector<double>& x, const std::vector<double>& y,
                               const std::vector<double>& grid) {
  std::vector<double> out(grid.size(), NAN);
  size_t j = 0;
  for (size_t i = 0; i < grid.size(); ++i) {
    double sum = 0.0;
    int n = 0;
    while (j < x.size() && x[j] <= grid[i]) {
      sum += y[j++];
      ++n;
    }
    out[i] = n ? sum / n : (i ? out[i - 1] : (y.empty() ? 0.0 : y.front()));
  }
  return out;
}

std::pair<double, double> MeanStd(const std::vector<double>& v) {
  if (v.empty()) return {NAN, NAN};
  double mean = 0.0;
  for (double x : v) mean += x;
  mean /= static_cast<double>(v.size());
  double var = 0.0;
  for (double x : v) var += (x - mean) * (x - mean);
  return {mean, v.size() > 1 ? std::sqrt(var / static_cast<double>(v.size() - 1)) : 0.0};
}

std::string Num(double v, int digits) {
  if (std::isnan(v)) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

int Reporter::Run(const std::vector<std::string>& sweeps) {
  std::error_code ec;
  fs::create_directories(out_, ec);
  if (ec) {
    std::cerr << "tells: report: cannot create " << out_ << ": " << ec.message() << "\n";
    return 1;
  }
  const grpc::Status st = Load(sweeps);
  if (!st.ok()) return ReportError("report", st);
  fs::create_directories(fs::path(out_) / "data");
  if (alices_.empty()) {
    std::cerr << "tells: report: no finished Alice in " << Join(sweeps, ", ") << "\n";
    return 1;
  }
  int rc = 0;
  rc |= Figure1();
  rc |= Figure2();
  rc |= Figure3();
  rc |= Figure4();
  Summary();
  std::cout << "report written to " << out_ << (rc ? " (some figures failed: is gnuplot installed?)" : "")
            << "\n";
  return rc ? 1 : 0;
}

grpc::Status Reporter::Load(const std::vector<std::string>& sweeps) {
  for (const auto& sweep : sweeps) {
    v1::ResultsReply one;
    grpc::Status st = FetchResults(c_, sweep, &one, 300);
    if (!st.ok()) return st;
    names_.push_back(Cat(one.sweep().id(), " (", one.sweep().name(), ")"));
    for (auto& j : *one.mutable_jobs()) *results_.add_jobs() = std::move(j);
  }
  Collect();
  return grpc::Status::OK;
}

std::vector<Alice> CollectAlices(const v1::ResultsReply& results) {
  std::vector<Alice> alices;
  std::map<int64_t, size_t> index;
  for (const auto& j : results.jobs()) {
    if (j.role() != v1::ROLE_ALICE || j.state() != v1::JOB_STATE_DONE) continue;
    Alice a;
    a.id = j.id();
    a.config = json::parse(j.config_json());
    a.key.game = a.config.value("game", "");
    // An Alice trained against the posterior base policy is her own kind in every
    // figure and table ("action/posterior"); the paper's claims read the others.
    a.key.regularizer = a.config.value("regularizer", "");
    if (a.config.value("base_policy", "prior") == "posterior") a.key.regularizer += "/posterior";
    a.key.info_in_return = a.config.value("info_in_return", true);
    a.key.beta = a.config.value("beta", 0.0);
    a.seed = a.config.value("seed", int64_t{0});
    a.m.insert(j.metrics().begin(), j.metrics().end());
    index[a.id] = alices.size();
    alices.push_back(std::move(a));
  }
  for (const auto& j : results.jobs()) {
    if (j.role() != v1::ROLE_BOB || j.state() != v1::JOB_STATE_DONE || !index.contains(j.alice_job()))
      continue;
    Alice& a = alices[index[j.alice_job()]];
    a.bobs.push_back(&j);
    if (a.best == nullptr ||
        j.metrics().at("normalized_length") < a.best->metrics().at("normalized_length")) {
      a.best = &j;
    }
  }
  for (const auto& j : results.jobs()) {
    if (j.role() != v1::ROLE_OBSERVER || j.state() != v1::JOB_STATE_DONE || !index.contains(j.alice_job()))
      continue;
    Alice& a = alices[index[j.alice_job()]];
    if (a.observer != nullptr) continue;
    a.observer = &j;
    for (const auto& [name, value] : j.metrics()) {
      if (IsObserverMetric(name)) a.m[name] = value;
    }
    if (j.metrics().contains("alice_length")) a.m["observer_alice_length"] = j.metrics().at("alice_length");
  }
  return alices;
}

void Reporter::Collect() {
  alices_ = CollectAlices(results_);
  std::set<std::string> iir;
  for (const auto& a : alices_) iir.insert(a.key.info_in_return ? "t" : "f");
  mixed_iir_ = iir.size() > 1;
}

bool Reporter::Fetch(bool curves, int64_t job, json* out) {
  v1::JobRef ref;
  ref.set_job_id(job);
  v1::CurvesReply curves_reply;
  v1::PolicyReply policy_reply;
  auto ctx = c_.Context(60);
  const grpc::Status st = curves ? c_.stub().Curves(ctx.get(), ref, &curves_reply)
                                 : c_.stub().Policy(ctx.get(), ref, &policy_reply);
  if (!st.ok()) {
    std::cerr << "tells: report: job " << job << ": " << st.error_message() << "\n";
    return false;
  }
  *out = curves ? json(CurvesJson(curves_reply.curves())) : json(PolicyJson(policy_reply.policy()));
  return true;
}

Series Curve(const json& curves, const char* name, double scale) {
  Series s;
  if (!curves.contains("step") || !curves.contains(name)) return s;
  s.x = curves["step"].get<std::vector<double>>();
  s.y = curves[name].get<std::vector<double>>();
  for (double& v : s.y) v *= scale;
  return s;
}

}  // namespace report

int Report(Connection& c, const std::vector<std::string>& sweeps, const std::string& out_dir) {
  return report::Reporter(c, out_dir).Run(sweeps);
}

}  // namespace tells
