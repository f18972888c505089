// The dashboard's views of `tells report` (api.h): its claims with their verdicts, the
// series of figures 2, 3 and 4, and Figure 1's view of one Alice's policy, all from the
// report's own code (client/report_internal.h).
#include <sstream>

#include "client/commands.h"
#include "client/dashboard/api.h"
#include "client/report_internal.h"
#include "client/results.h"
#include "common/base/strings.h"
#include "common/game/exact.h"
#include "common/job/result.h"

namespace tells::dashboard {
namespace {

using ojson = nlohmann::ordered_json;
using report::Alice;
using report::Series;

ojson SeriesJson(const Series& s) {
  ojson o;
  o["step"] = s.x;
  o["value"] = s.y;
  return o;
}

// A job's curves, or why not.
grpc::Status FetchCurves(Connection& c, int64_t job, nlohmann::json* out) {
  v1::JobRef ref;
  ref.set_job_id(job);
  v1::CurvesReply reply;
  auto ctx = c.Context(60);
  grpc::Status st = c.stub().Curves(ctx.get(), ref, &reply);
  if (st.ok()) *out = nlohmann::json(CurvesJson(reply.curves()));
  return st;
}

// Figure 2: per Alice with Bobs, her best Bob's curves and the mean over her Bobs, all
// of a panel on one grid (201 steps up to its longest Bob), given once per panel.
grpc::Status Figure2(Connection& c, const report::Reporter& r, ojson* panels) {
  struct Lines {
    const Alice* alice;
    std::vector<Series> lengths, beats;
    size_t best = 0;
  };
  std::map<std::string, std::vector<Lines>> by_panel;
  std::vector<std::string> order;
  for (const Alice& a : r.alices()) {
    if (a.best == nullptr) continue;
    const std::string panel = report::Panel(a.key, r.mixed_info_in_return());
    Lines l{&a, {}, {}, 0};
    for (const auto* b : a.bobs) {
      nlohmann::json curves;
      if (grpc::Status st = FetchCurves(c, b->id(), &curves); !st.ok()) return st;
      if (b == a.best) l.best = l.lengths.size();
      l.lengths.push_back(report::Curve(curves, "normalized_length", 1.0));
      l.beats.push_back(report::Curve(curves, "alice_beats_bob", 100.0));
    }
    if (!by_panel.contains(panel)) order.push_back(panel);
    by_panel[panel].push_back(std::move(l));
  }
  *panels = ojson::array();
  for (const auto& name : order) {
    double last = 0;
    for (const Lines& l : by_panel[name]) last = std::max(last, report::LastStep(l.lengths));
    ojson alices = ojson::array();
    ojson panel = {{"name", name}, {"step", report::MeanCurve({}, last).x}};
    for (const Lines& l : by_panel[name]) {
      const Alice& a = *l.alice;
      auto line = [last](const std::vector<Series>& curves) { return report::MeanCurve(curves, last).y; };
      // Members set one by one: a nested initializer list would copy every series.
      ojson alice = {{"alice", a.id},
                     {"beta", a.key.beta},
                     {"label", Cat("β=", report::BetaLabel(a.key.beta))},
                     {"color", report::Color(a.key.beta)},
                     {"best_bob", a.best->id()}};
      alice["best"]["normalized_length"] = line({l.lengths[l.best]});
      alice["best"]["alice_beats_bob"] = line({l.beats[l.best]});
      alice["mean"]["normalized_length"] = line(l.lengths);
      alice["mean"]["alice_beats_bob"] = line(l.beats);
      alices.push_back(std::move(alice));
    }
    panel["alices"] = std::move(alices);
    panels->push_back(std::move(panel));
  }
  return grpc::Status::OK;
}

// Figure 3: keydoor Alices' key choice over training and Bob's beats-or-ties rate.
grpc::Status Figure3(Connection& c, const report::Reporter& r, ojson* out) {
  std::map<report::GroupKey, std::vector<const Alice*>> groups;
  for (const Alice& a : r.alices()) {
    if (a.key.game == "keydoor") groups[a.key].push_back(&a);
  }
  ojson lines = ojson::array(), bars = ojson::array();
  for (const auto& [key, list] : groups) {
    std::vector<std::pair<Series, Series>> curves;
    for (const Alice* a : list) {
      nlohmann::json cj;
      if (grpc::Status st = FetchCurves(c, a->id, &cj); !st.ok()) return st;
      curves.emplace_back(report::Curve(cj, "master_key", 100.0), report::Curve(cj, "own_key", 100.0));
    }
    const report::KeyChoice k = report::MeanKeyChoice(curves);
    const std::string label = report::Label(key, r.mixed_info_in_return());
    lines.push_back({{"label", label},
                     {"color", report::Color(key.beta)},
                     {"dashed", !key.info_in_return},
                     {"step", k.step},
                     {"master", k.master},
                     {"own", k.own}});
    for (const bool master : {false, true}) {
      const std::vector<double> v = report::BeatsOrTiesPerAlice(list, master);
      if (v.empty()) continue;
      const auto [mean, sd] = report::MeanStd(v);
      bars.push_back({{"label", Cat(label, master ? ", master key" : "")},
                      {"color", report::Color(key.beta)},
                      {"mean", mean},
                      {"std", sd},
                      {"n", v.size()}});
    }
  }
  *out = {{"lines", lines}, {"bars", bars}};
  return grpc::Status::OK;
}

// Figure 4: per panel and group, the observer's p(true goal) and bits over Alice's steps.
grpc::Status Figure4(Connection& c, const report::Reporter& r, ojson* panels) {
  std::map<std::string, std::map<report::GroupKey, std::vector<const Alice*>>> groups;
  std::vector<std::string> order;
  for (const Alice& a : r.alices()) {
    if (a.observer == nullptr) continue;
    const std::string panel = report::Panel(a.key, r.mixed_info_in_return());
    if (!groups.contains(panel)) order.push_back(panel);
    groups[panel][a.key].push_back(&a);
  }
  *panels = ojson::array();
  for (const auto& name : order) {
    ojson lines = ojson::array();
    for (const auto& [key, list] : groups[name]) {
      std::vector<Series> p_true, bits;
      for (const Alice* a : list) {
        nlohmann::json curves;
        if (grpc::Status st = FetchCurves(c, a->observer->id(), &curves); !st.ok()) return st;
        p_true.push_back(report::Curve(curves, "observer_p_true", 1.0));
        bits.push_back(report::Curve(curves, "observer_bits", 1.0));
      }
      const report::Band p = report::ObservedBand(p_true), b = report::ObservedBand(bits);
      if (p.mean.empty()) continue;
      lines.push_back({{"label", Cat("β=", report::BetaLabel(key.beta))},
                       {"color", report::Color(key.beta)},
                       {"alices", list.size()},
                       {"p_true", {{"mean", p.mean}, {"std", p.std}}},
                       {"bits", {{"mean", b.mean}, {"std", b.std}}}});
    }
    panels->push_back({{"name", name}, {"lines", lines}});
  }
  return grpc::Status::OK;
}

}  // namespace

Reply ReportData(Connection& c, const Params& params) {
  const auto it = params.find("sweeps");
  const std::vector<std::string> sweeps =
      it == params.end() ? std::vector<std::string>() : SplitList(it->second);
  if (sweeps.empty()) return ErrorReply(400, "sweeps: give one or more sweep ids or names, e.g. ?sweeps=1,2");
  report::Reporter r(c, "");
  if (grpc::Status st = r.Load(sweeps); !st.ok()) return ErrorReply(st);
  ojson claims = ojson::array();
  for (const auto& claim : r.CheckClaims()) {
    claims.push_back({{"statement", claim.statement},
                      {"verdict", claim.verdict},
                      {"detail", claim.detail},
                      {"beyond_paper", claim.beyond_paper}});
  }
  ojson fig2, fig3, fig4;
  if (grpc::Status st = Figure2(c, r, &fig2); !st.ok()) return ErrorReply(st);
  if (grpc::Status st = Figure3(c, r, &fig3); !st.ok()) return ErrorReply(st);
  if (grpc::Status st = Figure4(c, r, &fig4); !st.ok()) return ErrorReply(st);
  ojson out = {{"sweeps", sweeps}, {"alices", r.alices().size()}};
  out["claims"] = std::move(claims);
  out["figure2"] = std::move(fig2);
  out["figure3"] = std::move(fig3);
  out["figure4"] = std::move(fig4);
  return JsonReply(out);
}

Reply JobPolicy(Connection& c, const std::string& sweep, int64_t job) {
  v1::JobSummary summary;
  if (grpc::Status st = FetchJob(c, sweep, job, &summary); !st.ok()) return ErrorReply(st);
  if (summary.role() != v1::ROLE_ALICE)
    return ErrorReply(404, Cat("job ", job, " is not an Alice: no policy"));
  v1::JobRef ref;
  ref.set_job_id(job);
  v1::PolicyReply reply;
  auto ctx = c.Context(60);
  if (grpc::Status st = c.stub().Policy(ctx.get(), ref, &reply); !st.ok()) return ErrorReply(st);
  const auto config = nlohmann::json::parse(summary.config_json(), nullptr, false);
  auto game = report::GameOf(config);
  if (!game.ok())
    return ErrorReply(502, Cat("job ", job, ": its map does not load: ", game.status().message()));
  const Game& g = **game;
  const std::vector<double> pi(reply.policy().pi().begin(), reply.policy().pi().end());
  if (static_cast<int>(pi.size()) != g.num_goals() * g.num_states() * kNumActions)
    return ErrorReply(502, Cat("job ", job, ": the policy does not fit its map"));
  const std::string regularizer = config.value("regularizer", "action");
  const ExactEval e = EvaluateExact(g, pi, g.max_steps());
  ojson heat = ojson::array(), walls = ojson::array();
  for (int goal = 0; goal < g.num_goals(); ++goal)
    heat.push_back(report::PolicyHeat(g, e, regularizer, goal));
  for (int cell = 0; cell < g.num_cells(); ++cell) {
    if (g.is_wall(cell)) walls.push_back(cell);
  }
  ojson out = PolicyJson(reply.policy());
  out["job"] = job;
  out["view"] = {{"regularizer", regularizer},
                 {"measure", regularizer == "state" ? "log2 p(s|g)/p(s), bits" : "KL[π_g‖π_0], bits"},
                 {"heat", heat},
                 {"walls", walls}};
  return JsonReply(out);
}

}  // namespace tells::dashboard
