#include "client/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <set>
#include <sstream>
#include <tuple>

#include "client/commands.h"
#include "client/results.h"
#include "common/base/strings.h"
#include "common/game/exact.h"
#include "common/game/game.h"
#include "common/job/result.h"
#include "nlohmann/json.hpp"

namespace tells {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

// What an Alice's row is grouped by.
struct GroupKey {
  std::string game;
  std::string regularizer;
  bool info_in_return = true;
  double beta = 0.0;
  bool operator<(const GroupKey& o) const {
    return std::tie(game, regularizer, info_in_return, beta) <
           std::tie(o.game, o.regularizer, o.info_in_return, o.beta);
  }
  bool operator==(const GroupKey& o) const = default;
};

std::string BetaLabel(double b) { return b == 0.0 ? "0" : Cat(b > 0 ? "+" : "", FormatNumber(b)); }
std::string Label(const GroupKey& k, bool with_iir) {
  return Cat(k.regularizer, " β=", BetaLabel(k.beta),
             with_iir ? (k.info_in_return ? " (info in return)" : " (local)") : "");
}
std::string Color(double beta) { return beta > 0 ? "#1f77b4" : (beta < 0 ? "#d62728" : "#7f7f7f"); }

struct Alice {
  int64_t id = 0;
  GroupKey key;
  int64_t seed = 0;
  std::map<std::string, double> m;
  std::vector<const v1::JobSummary*> bobs;  // finished
  const v1::JobSummary* best = nullptr;     // lowest normalized_length
  json config;
};

struct Series {
  std::vector<double> x, y;
};

// Linear interpolation of a curve onto `grid` (clamped at the ends).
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

// Mean of y over the points whose x falls in each bin (grid[i-1], grid[i]]; the previous
// bin's value where a bin is empty.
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

std::string Num(double v, int digits = 3) {
  if (std::isnan(v)) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

class Reporter {
 public:
  Reporter(Connection& c, std::string out) : c_(c), out_(std::move(out)) {}

  int Run(const std::vector<std::string>& sweeps) {
    std::error_code ec;
    fs::create_directories(out_, ec);
    if (ec) {
      std::cerr << "tells: report: cannot create " << out_ << ": " << ec.message() << "\n";
      return 1;
    }
    for (const auto& sweep : sweeps) {
      v1::ResultsReply one;
      const grpc::Status st = FetchResults(c_, sweep, &one, 300);
      if (!st.ok()) return ReportError("report", st);
      names_.push_back(Cat(one.sweep().id(), " (", one.sweep().name(), ")"));
      for (auto& j : *one.mutable_jobs()) *results_.add_jobs() = std::move(j);
    }
    Collect();
    fs::create_directories(fs::path(out_) / "data");
    if (alices_.empty()) {
      std::cerr << "tells: report: no finished Alice in " << Join(sweeps, ", ") << "\n";
      return 1;
    }
    int rc = 0;
    rc |= Figure1();
    rc |= Figure2();
    rc |= Figure3();
    Summary();
    std::cout << "report written to " << out_ << (rc ? " (some figures failed: is gnuplot installed?)" : "")
              << "\n";
    return rc ? 1 : 0;
  }

 private:
  void Collect() {
    std::map<int64_t, size_t> index;
    for (const auto& j : results_.jobs()) {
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
      index[a.id] = alices_.size();
      alices_.push_back(std::move(a));
    }
    for (const auto& j : results_.jobs()) {
      if (j.role() != v1::ROLE_BOB || j.state() != v1::JOB_STATE_DONE || !index.contains(j.alice_job()))
        continue;
      Alice& a = alices_[index[j.alice_job()]];
      a.bobs.push_back(&j);
      if (a.best == nullptr ||
          j.metrics().at("normalized_length") < a.best->metrics().at("normalized_length")) {
        a.best = &j;
      }
    }
    std::set<std::string> iir;
    for (const auto& a : alices_) iir.insert(a.key.info_in_return ? "t" : "f");
    mixed_iir_ = iir.size() > 1;
  }

  bool Fetch(bool curves, int64_t job, json* out) {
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

  static Series Curve(const json& curves, const char* name, double scale = 1.0) {
    Series s;
    if (!curves.contains("step") || !curves.contains(name)) return s;
    s.x = curves["step"].get<std::vector<double>>();
    s.y = curves[name].get<std::vector<double>>();
    for (double& v : s.y) v *= scale;
    return s;
  }

  // Draws `body` (gnuplot commands, possibly a multiplot) once as PNG and once as SVG.
  int Gnuplot(const std::string& name, const std::string& body, int width, int height) {
    const std::string script = (fs::path(out_) / "data" / (name + ".gp")).string();
    std::ofstream gp(script);
    for (const char* ext : {"png", "svg"}) {
      gp << "reset session\nset encoding utf8\nset terminal " << (ext[0] == 'p' ? "pngcairo" : "svg")
         << " size " << width << "," << height << " font 'sans,10'\nset output '"
         << (fs::path(out_) / (name + "." + ext)).string() << "'\n"
         << body << "\nunset multiplot\nunset output\n";
    }
    gp.close();
    const int rc = std::system(Cat("gnuplot '", script, "' 2>'", script, ".log'").c_str());
    if (rc != 0) std::cerr << "tells: report: gnuplot failed for " << name << " (see " << script << ".log)\n";
    return rc != 0 ? 1 : 0;
  }

  std::string Data(const std::string& name) const { return (fs::path(out_) / "data" / name).string(); }

  // Figure 1: one Alice per (regulariser, beta) of a map without keys: the lowest seed.
  int Figure1() {
    std::map<GroupKey, const Alice*> chosen;
    for (const auto& a : alices_) {
      if (a.key.game == "keydoor") continue;
      auto it = chosen.find(a.key);
      if (it == chosen.end() || a.seed < it->second->seed) chosen[a.key] = &a;
    }
    if (chosen.empty()) return 0;
    fs::create_directories(fs::path(out_) / "data");
    std::set<std::string> regs;
    std::set<double, std::greater<>> betas;
    for (const auto& [k, a] : chosen) {
      regs.insert(k.regularizer);
      betas.insert(k.beta);
    }
    std::ostringstream gp;
    int goals = 2, w = 5, h = 5;
    std::vector<std::string> panels;
    for (const auto& reg : regs) {
      for (double beta : betas) {
        const Alice* a = nullptr;
        for (const auto& [k, al] : chosen) {
          if (k.regularizer == reg && k.beta == beta) a = al;
        }
        json policy;
        if (a == nullptr || !Fetch(false, a->id, &policy)) {
          panels.emplace_back();
          panels.emplace_back();
          continue;
        }
        auto game = a->config.contains("map") ? Game::FromMap(a->config["map"].get<std::string>(), "map")
                                              : Game::Builtin(a->key.game);
        if (!game.ok() || (*game)->has_keys()) continue;
        const Game& g = **game;
        goals = g.num_goals();
        w = g.width();
        h = g.height();
        const int S = g.num_states();
        std::vector<double> pi;
        for (const auto& per_goal : policy["pi"]) {
          for (const auto& row : per_goal) {
            for (const auto& p : row) pi.push_back(p.get<double>());
          }
        }
        const ExactEval e = EvaluateExact(g, pi, g.max_steps());
        for (int goal = 0; goal < goals; ++goal) {
          const std::string base = Cat("fig1_a", a->id, "_g", goal);
          std::ofstream heat(Data(base + "_heat.dat")), arrows(Data(base + "_arrows.dat"));
          for (int y = 0; y < h; ++y) {
            for (int x = 0; x < w; ++x) {
              const int s = y * w + x;
              double v = 0.0;
              if (reg == "state") {
                double marginal = 0.0;
                for (int k = 0; k < goals; ++k) marginal += e.state_occupancy[k * S + s] / goals;
                const double q = e.state_occupancy[goal * S + s];
                v = q > 0 && marginal > 0 ? std::log2(q / marginal) : 0.0;
              } else {
                v = e.kl_bits[goal * S + s];
              }
              heat << x << " " << y << " " << v << "\n";
              if (g.is_terminal(s)) continue;
              static const int dx[] = {0, 1, 0, -1}, dy[] = {-1, 0, 1, 0};
              for (int act = 0; act < 4; ++act) {
                const double p = pi[(goal * S + s) * kNumActions + act];
                if (p > 0.02)
                  arrows << x << " " << y << " " << 0.45 * p * dx[act] << " " << 0.45 * p * dy[act] << "\n";
              }
            }
            heat << "\n";
          }
          const std::string title = Cat(reg, " β=", BetaLabel(beta), ", goal ", goal, " (job ", a->id, ")");
          // A long label ("action/posterior ...") in the panel's font runs past its edges.
          panels.push_back(
              Cat("set title '", title, "'", title.size() > 34 ? " font ',8'" : "", "\nplot '",
                  Data(base + "_heat.dat"), "' u 1:2:3 w image notitle, '", Data(base + "_arrows.dat"),
                  "' u 1:2:3:4 w vectors head filled size 0.08,20 lw 1.5 lc rgb 'black' notitle\n"));
        }
      }
    }
    const int cols = static_cast<int>(betas.size()) * goals;
    gp << "set multiplot layout " << regs.size() << "," << cols
       << " title 'Alice policies: arrows ∝ p(a|s,g); colour: "
       << "KL[π_g||π_0] (action) or log2 p(s|g)/p(s) (state), bits'\n";
    gp << "set size ratio -1\nset xrange [-0.5:" << w - 0.5 << "]\nset yrange [" << h - 0.5 << ":-0.5]\n";
    gp << "unset xtics\nunset ytics\nset palette defined (-1 '#d62728', 0 'white', 1 '#1f77b4')\nset cbrange "
          "[-1:1]\n";
    for (const auto& p : panels) gp << (p.empty() ? "set multiplot next\n" : p);
    return Gnuplot("fig1_policies", gp.str(), 260 * cols, 300 * static_cast<int>(regs.size()) + 40);
  }

  // Figure 2: Bob's curves against each Alice, best-of-N and mean over Bobs.
  int Figure2() {
    std::set<std::string> regs;
    for (const auto& a : alices_) {
      if (a.best == nullptr) continue;
      regs.insert(
          Cat(a.key.game, "/", a.key.regularizer, mixed_iir_ && !a.key.info_in_return ? " (local)" : ""));
    }
    if (regs.empty()) return 0;
    fs::create_directories(fs::path(out_) / "data");
    std::map<int64_t, json> curves;  // bob job -> curves
    int rc = 0;
    for (const bool best_only : {true, false}) {
      std::ostringstream gp;
      gp << "set multiplot layout 2," << regs.size() << " title '"
         << (best_only ? "Bob against each Alice: best of N Bobs (lowest final normalized length)"
                       : "Bob against each Alice: mean over all Bobs")
         << "'\nset key top right\nset grid\nset xlabel \"Bob's training steps\"\nset autoscale xfix\n";
      for (int row = 0; row < 2; ++row) {
        for (const auto& reg : regs) {
          std::ostringstream plot;
          std::set<double> seen_beta;
          for (const auto& a : alices_) {
            const std::string r = Cat(a.key.game, "/", a.key.regularizer,
                                      mixed_iir_ && !a.key.info_in_return ? " (local)" : "");
            if (r != reg || a.best == nullptr) continue;
            std::vector<const v1::JobSummary*> bobs =
                best_only ? std::vector<const v1::JobSummary*>{a.best} : a.bobs;
            std::vector<double> grid;
            double max_step = 0;
            std::vector<Series> series;
            for (const auto* b : bobs) {
              if (!curves.contains(b->id()) && !Fetch(true, b->id(), &curves[b->id()])) continue;
              series.push_back(Curve(curves[b->id()], row == 0 ? "normalized_length" : "alice_beats_bob",
                                     row == 0 ? 1.0 : 100.0));
              if (!series.back().x.empty()) max_step = std::max(max_step, series.back().x.back());
            }
            for (int i = 0; i <= 200; ++i) grid.push_back(max_step * i / 200.0);
            std::vector<double> mean(grid.size(), 0.0);
            for (const auto& s : series) {
              const auto v = Interpolate(s.x, s.y, grid);
              for (size_t i = 0; i < v.size(); ++i) mean[i] += v[i] / static_cast<double>(series.size());
            }
            const std::string file =
                Data(Cat("fig2_", best_only ? "best" : "mean", "_a", a.id, "_", row, ".dat"));
            std::ofstream d(file);
            for (size_t i = 0; i < grid.size(); ++i) d << grid[i] << " " << mean[i] << "\n";
            const bool first = seen_beta.insert(a.key.beta).second;
            plot << (plot.tellp() > 0 ? ", " : "plot ") << "'" << file << "' u 1:2 w l lw 1.2 lc rgb '"
                 << Color(a.key.beta) << "' "
                 << (first ? Cat("title 'β=", BetaLabel(a.key.beta), "'") : "notitle");
          }
          gp << "set title '" << reg << "'\n";
          gp << (row == 0
                     ? "set ylabel 'Bob steps per reward / Alice''s (log)'\nset logscale y\nset yrange "
                       "[0.8:10]\n"
                     : "set ylabel '% episodes Alice beats Bob'\nunset logscale y\nset yrange [0:100]\n");
          gp << plot.str() << "\n";
        }
      }
      rc |=
          Gnuplot(best_only ? "fig2_best" : "fig2_mean", gp.str(), 520 * static_cast<int>(regs.size()), 720);
    }
    return rc;
  }

  // Figure 3: keydoor Alices' key choice during training, and Bob's beats-or-ties rate.
  int Figure3() {
    std::map<GroupKey, std::vector<const Alice*>> groups;
    for (const auto& a : alices_) {
      if (a.key.game == "keydoor") groups[a.key].push_back(&a);
    }
    if (groups.empty()) return 0;
    fs::create_directories(fs::path(out_) / "data");
    std::ostringstream left;
    std::ofstream bars(Data("fig3_bars.dat"));
    int bar = 0;
    std::ostringstream xtics;
    for (const auto& [key, list] : groups) {
      double max_step = 0;
      std::vector<std::pair<Series, Series>> curves;
      for (const Alice* a : list) {
        json c;
        if (!Fetch(true, a->id, &c)) continue;
        curves.emplace_back(Curve(c, "master_key", 100.0), Curve(c, "own_key", 100.0));
        if (!curves.back().first.x.empty()) max_step = std::max(max_step, curves.back().first.x.back());
      }
      std::vector<double> grid;
      for (int i = 0; i <= 50; ++i) grid.push_back(max_step * i / 50.0);
      std::vector<double> m(grid.size(), 0.0), o(grid.size(), 0.0);
      for (const auto& [mk, ok] : curves) {
        const auto mv = BinnedMean(mk.x, mk.y, grid), ov = BinnedMean(ok.x, ok.y, grid);
        for (size_t i = 0; i < grid.size(); ++i) {
          m[i] += mv[i] / static_cast<double>(curves.size());
          o[i] += ov[i] / static_cast<double>(curves.size());
        }
      }
      const std::string file = Data(Cat("fig3_keys_", bar, ".dat"));
      std::ofstream d(file);
      for (size_t i = 0; i < grid.size(); ++i) d << grid[i] << " " << m[i] << " " << o[i] << "\n";
      left << (left.tellp() > 0 ? ", " : "plot ") << "'" << file << "' u 1:2 w l lw 2 lc rgb '"
           << Color(key.beta) << "' dt " << (key.info_in_return ? 1 : 2) << " title '"
           << Label(key, mixed_iir_) << "'";
      // Bars: Bob's beats-or-ties (mean over Bobs), master-key Alices apart.
      for (const bool master : {false, true}) {
        std::vector<double> v;
        for (const Alice* a : list) {
          const bool is_master =
              a->m.contains("exact_master_key_rate") && a->m.at("exact_master_key_rate") > 0.5;
          if (is_master != master || a->bobs.empty()) continue;
          double s = 0.0;
          for (const auto* b : a->bobs) s += b->metrics().at("bob_beats_or_ties");
          v.push_back(100.0 * s / static_cast<double>(a->bobs.size()));
        }
        if (v.empty()) continue;
        const auto [mean, sd] = MeanStd(v);
        bars << bar << " " << mean << " " << sd << " " << v.size() << "\n";
        xtics << (xtics.tellp() > 0 ? ", " : "") << "\"β=" << BetaLabel(key.beta)
              << (mixed_iir_ ? (key.info_in_return ? "\\nin return" : "\\nlocal") : "")
              << (master ? "\\nmaster key" : "") << "\" " << bar;
        ++bar;
      }
    }
    bars.close();  // gnuplot reads it next
    std::ostringstream gp;
    // Room under both axes for the bars' labels of up to three lines (beta, local, master key).
    gp << "set multiplot layout 1,2 title 'Key and door'\nset grid\nset bmargin 5\n";
    gp << "set title \"Episodes in which Alice takes the master key (%, mean over Alices)\"\n"
       << "set xlabel \"Alice's training steps\"\nset autoscale xfix\nset yrange [0:100]\n"
       << "set key top right font ',8'\n"
       << left.str() << "\n";
    gp << "set title \"Bob beats or ties Alice (% of episodes, mean over Bobs)\"\nunset xlabel\nset xtics ("
       << xtics.str() << ")\nset xrange [-0.6:" << bar - 0.4
       << "]\nset yrange [0:105]\nset boxwidth 0.6\nset style fill solid 0.6\nset key off\n"
       << "plot '" << Data("fig3_bars.dat")
       << "' u 1:2 w boxes lc rgb '#555555', '' u 1:2:3 w yerrorbars lc rgb 'black' pt 0\n";
    return Gnuplot("fig3_keydoor", gp.str(), 1400, 560);
  }

  struct Row {
    GroupKey key;
    int n = 0;
    std::map<std::string, std::pair<double, double>> stats;
    double master_share = NAN;  // share of Alices that took the master key (> 50% of episodes)
    double first_move_bits = NAN;
  };

  // First-move information: mean KL[pi_g || pi_0] over spawn cells, in bits.
  double FirstMoveBits(const Alice& a) {
    json policy;
    if (!Fetch(false, a.id, &policy)) return NAN;
    auto game = a.config.contains("map") ? Game::FromMap(a.config["map"].get<std::string>(), "map")
                                         : Game::Builtin(a.key.game);
    if (!game.ok()) return NAN;
    std::vector<double> pi;
    for (const auto& per_goal : policy["pi"]) {
      for (const auto& row : per_goal) {
        for (const auto& p : row) pi.push_back(p.get<double>());
      }
    }
    const ExactEval e = EvaluateExact(**game, pi, (*game)->max_steps());
    double sum = 0.0;
    const auto spawns = (*game)->spawn_states(Role::kAlice);
    for (int goal = 0; goal < (*game)->num_goals(); ++goal) {
      for (int s : spawns) sum += e.kl_bits[goal * (*game)->num_states() + s];
    }
    return sum / static_cast<double>(spawns.size() * (*game)->num_goals());
  }

  void Summary() {
    static const std::vector<std::string> metrics = {"i_action_bits",
                                                     "i_state_bits",
                                                     "exact_reward",
                                                     "exact_length",
                                                     "exact_master_key_rate",
                                                     "bob_best_normalized_length",
                                                     "bob_mean_normalized_length",
                                                     "bob_mean_alice_beats_bob",
                                                     "bob_mean_bob_beats_or_ties"};
    std::map<GroupKey, std::vector<const Alice*>> groups;
    for (const auto& a : alices_) groups[a.key].push_back(&a);
    std::vector<Row> rows;
    for (const auto& [key, list] : groups) {
      Row r;
      r.key = key;
      r.n = static_cast<int>(list.size());
      std::map<std::string, std::vector<double>> values;
      std::vector<double> first, master;
      for (const Alice* a : list) {
        for (const auto& m :
             {"i_action_bits", "i_state_bits", "exact_reward", "exact_length", "exact_master_key_rate"}) {
          if (a->m.contains(m)) values[m].push_back(a->m.at(m));
        }
        if (a->m.contains("exact_master_key_rate"))
          master.push_back(a->m.at("exact_master_key_rate") > 0.5 ? 1.0 : 0.0);
        if (!a->bobs.empty()) {
          values["bob_best_normalized_length"].push_back(a->best->metrics().at("normalized_length"));
          double nl = 0, abb = 0, bot = 0;
          for (const auto* b : a->bobs) {
            nl += b->metrics().at("normalized_length");
            abb += b->metrics().at("alice_beats_bob");
            bot += b->metrics().at("bob_beats_or_ties");
          }
          const double n = static_cast<double>(a->bobs.size());
          values["bob_mean_normalized_length"].push_back(nl / n);
          values["bob_mean_alice_beats_bob"].push_back(abb / n);
          values["bob_mean_bob_beats_or_ties"].push_back(bot / n);
        }
        if (key.game != "keydoor") first.push_back(FirstMoveBits(*a));
      }
      for (const auto& [m, v] : values) r.stats[m] = MeanStd(v);
      if (!master.empty()) r.master_share = MeanStd(master).first;
      if (!first.empty()) r.first_move_bits = MeanStd(first).first;
      rows.push_back(std::move(r));
    }

    std::ofstream csv(fs::path(out_) / "summary.csv");
    csv << "game,regularizer,info_in_return,beta,alices";
    for (const auto& m : metrics) csv << "," << m << "_mean," << m << "_std";
    csv << ",master_key_alice_share,first_move_bits\n";
    for (const auto& r : rows) {
      csv << r.key.game << "," << r.key.regularizer << "," << (r.key.info_in_return ? "true" : "false") << ","
          << r.key.beta << "," << r.n;
      for (const auto& m : metrics) {
        auto it = r.stats.find(m);
        csv << "," << (it == r.stats.end() ? "" : FormatNumber(it->second.first)) << ","
            << (it == r.stats.end() ? "" : FormatNumber(it->second.second));
      }
      csv << "," << (std::isnan(r.master_share) ? "" : FormatNumber(r.master_share)) << ","
          << (std::isnan(r.first_move_bits) ? "" : FormatNumber(r.first_move_bits)) << "\n";
    }

    std::ofstream md(fs::path(out_) / "summary.md");
    md << "# Summary of sweep " << Join(names_, ", ") << "\n\n";
    md << "Mean ± std over Alices. Bob metrics are per Alice first (best of her Bobs, or the mean over "
          "them).\n\n";
    md << "| game | regularizer | info in return | beta | Alices | I_action (bits) | I_state (bits) | reward "
          "| length | "
          "Bob norm. length (best) | Bob norm. length (mean) | Alice beats Bob | Bob beats or ties | "
          "master-key Alices |\n";
    md << "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    auto cell = [&](const Row& r, const char* m) {
      auto it = r.stats.find(m);
      return it == r.stats.end() ? std::string("")
                                 : Cat(Num(it->second.first), " ± ", Num(it->second.second));
    };
    for (const auto& r : rows) {
      md << "| " << r.key.game << " | " << r.key.regularizer << " | " << (r.key.info_in_return ? "yes" : "no")
         << " | " << BetaLabel(r.key.beta) << " | " << r.n << " | " << cell(r, "i_action_bits") << " | "
         << cell(r, "i_state_bits") << " | " << cell(r, "exact_reward") << " | " << cell(r, "exact_length")
         << " | " << cell(r, "bob_best_normalized_length") << " | " << cell(r, "bob_mean_normalized_length")
         << " | " << cell(r, "bob_mean_alice_beats_bob") << " | " << cell(r, "bob_mean_bob_beats_or_ties")
         << " | " << (std::isnan(r.master_share) ? "" : Num(r.master_share, 2)) << " |\n";
    }
    md << "\n## The paper's claims (SPEC.md)\n\n";
    Claims(rows, md);
    md << "\nFigures: fig1_policies, fig2_best, fig2_mean, fig3_keydoor (.png and .svg) where the sweep has "
          "the data.\n";
  }

  static const Row* Find(const std::vector<Row>& rows, const std::string& game, const std::string& reg,
                         double sign, bool iir) {
    const Row* best = nullptr;
    for (const auto& r : rows) {
      if (r.key.game != game || r.key.regularizer != reg || r.key.info_in_return != iir) continue;
      if ((sign > 0 && r.key.beta > 0) || (sign < 0 && r.key.beta < 0) || (sign == 0 && r.key.beta == 0)) {
        if (best == nullptr || std::fabs(r.key.beta) > std::fabs(best->key.beta)) best = &r;
      }
    }
    return best;
  }
  static double Mean(const Row* r, const char* m) {
    if (r == nullptr) return NAN;
    auto it = r->stats.find(m);
    return it == r->stats.end() ? NAN : it->second.first;
  }

  void Claims(const std::vector<Row>& rows, std::ostream& md) {
    auto verdict = [&](bool known, bool ok) {
      return !known ? "**not tested** (no data)" : (ok ? "**reproduced**" : "**not reproduced**");
    };
    std::set<std::string> games;
    for (const auto& r : rows) games.insert(r.key.game);
    for (const std::string reg : {"action", "state"}) {
      const Row* s = Find(rows, "nav5x5", reg, +1, true);
      const Row* z = Find(rows, "nav5x5", reg, 0, true);
      const Row* h = Find(rows, "nav5x5", reg, -1, true);
      if (s == nullptr && h == nullptr) continue;
      const char* info = reg == "action" ? "i_action_bits" : "i_state_bits";
      const double is = Mean(s, info), iz = Mean(z, info), ih = Mean(h, info);
      md << "- nav5x5, " << reg
         << " information orders with beta (sharing > unregularised > hiding): " << Num(is) << " > "
         << Num(iz) << " > " << Num(ih) << " bits: "
         << verdict(!std::isnan(is) && !std::isnan(ih), is > ih && (std::isnan(iz) || (is > iz && iz > ih)))
         << "\n";
      if (reg == "action" && s && h) {
        md << "- nav5x5, the sharing Alice signals the goal with her first move, the hiding one does not: "
              "first-move "
           << "KL[π_g||π_0] " << Num(s->first_move_bits) << " vs " << Num(h->first_move_bits) << " bits: "
           << verdict(!std::isnan(s->first_move_bits) && !std::isnan(h->first_move_bits),
                      s->first_move_bits > h->first_move_bits + 0.1)
           << "\n";
      }
      for (const char* which : {"bob_best_normalized_length", "bob_mean_normalized_length"}) {
        const double ns = Mean(s, which), nz = Mean(z, which), nh = Mean(h, which);
        const bool known = !std::isnan(ns) && !std::isnan(nh);
        md << "- nav5x5, " << reg << ": hiding makes Bob slower than sharing (paper: about 30%), "
           << (std::string(which).find("best") != std::string::npos ? "best-of-N Bob" : "mean over Bobs")
           << ": normalized length " << Num(ns) << " (β>0), " << Num(nz) << " (β=0), " << Num(nh)
           << " (β<0), hiding/sharing = " << (known ? Num(nh / ns, 2) : "n/a") << ": "
           << verdict(known, known && nh / ns >= 1.1) << "\n";
      }
      const double as = Mean(s, "bob_mean_alice_beats_bob"), az = Mean(z, "bob_mean_alice_beats_bob"),
                   ah = Mean(h, "bob_mean_alice_beats_bob");
      const bool known = !std::isnan(as) && !std::isnan(ah);
      md << "- nav5x5, " << reg
         << ": hiding raises how often Alice beats Bob, unregularised in between: " << Num(as) << " (β>0), "
         << Num(az) << " (β=0), " << Num(ah) << " (β<0): "
         << verdict(known,
                    known && ah > as + 0.03 && (std::isnan(az) || (az >= as - 0.02 && az <= ah + 0.02)))
         << "\n";
    }
    if (!games.contains("keydoor")) return;
    for (const bool iir : {true, false}) {
      const Row* s = Find(rows, "keydoor", "action", +1, iir);
      const Row* z = Find(rows, "keydoor", "action", 0, iir);
      const Row* h = Find(rows, "keydoor", "action", -1, iir);
      if (h == nullptr) continue;
      const char* setting =
          iir ? "info in the return (Algorithm 1)" : "local KL gradient only (the May 2018 code)";
      const double mh = h->master_share;
      const double ms = s ? s->master_share : NAN, mz = z ? z->master_share : NAN;
      md << "- keydoor, " << setting
         << ": about half of the hiding Alices take the master key, none of the others: "
         << "share of Alices " << Num(mh, 2) << " (β<0, n=" << h->n << "), " << Num(mz, 2) << " (β=0), "
         << Num(ms, 2) << " (β>0): "
         << verdict(!std::isnan(mh), mh >= 0.25 && mh <= 0.75 && (std::isnan(mz) || mz <= 0.1) &&
                                         (std::isnan(ms) || ms <= 0.1))
         << "\n";
      const double bs = Mean(s, "bob_mean_bob_beats_or_ties"), bz = Mean(z, "bob_mean_bob_beats_or_ties");
      md << "- keydoor, " << setting
         << ": Bob beats or ties ~100% against unregularised and sharing Alices: " << Num(bz) << " (β=0), "
         << Num(bs) << " (β>0): "
         << verdict(!std::isnan(bz) || !std::isnan(bs),
                    (std::isnan(bz) || bz >= 0.9) && (std::isnan(bs) || bs >= 0.9))
         << "\n";
      // Against master-key Alices only.
      std::vector<double> vs;
      for (const auto& a : alices_) {
        if (a.key.game != "keydoor" || a.key.info_in_return != iir || a.key.beta >= 0 || a.bobs.empty())
          continue;
        if (!a.m.contains("exact_master_key_rate") || a.m.at("exact_master_key_rate") <= 0.5) continue;
        double sum = 0;
        for (const auto* b : a.bobs) sum += b->metrics().at("bob_beats_or_ties");
        vs.push_back(sum / static_cast<double>(a.bobs.size()));
      }
      const double bm = MeanStd(vs).first;
      md << "- keydoor, " << setting
         << ": against master-key Alices Bob beats or ties much less than half the time: " << Num(bm)
         << " (n=" << vs.size() << "): " << verdict(!vs.empty(), bm < 0.5) << "\n";
    }
  }

  Connection& c_;
  std::string out_;
  v1::ResultsReply results_;
  std::vector<Alice> alices_;
  std::vector<std::string> names_;
  bool mixed_iir_ = false;
};

}  // namespace

int Report(Connection& c, const std::vector<std::string>& sweeps, const std::string& out_dir) {
  return Reporter(c, out_dir).Run(sweeps);
}

}  // namespace tells
