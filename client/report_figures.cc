// `tells report`'s figures (report.h), drawn by gnuplot.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <set>
#include <sstream>

#include "client/report_internal.h"
#include "common/base/strings.h"
#include "common/game/exact.h"
#include "common/game/game.h"

namespace tells::report {

namespace fs = std::filesystem;

// Draws `body` (gnuplot commands, possibly a multiplot) once as PNG and once as SVG.
int Reporter::Gnuplot(const std::string& name, const std::string& body, int width, int height) {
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

std::string Reporter::Data(const std::string& name) const {
  return (fs::path(out_) / "data" / name).string();
}

// Figure 1: one Alice per (regulariser, beta) of a map without keys: the lowest seed.
// One Alice's panels of Figure 1, a goal each: her policy's arrows over the heat of
// KL[pi_g || pi_0] (action) or log2 p(s|g)/p(s) (state).
void Reporter::Figure1Panels(const Alice& a, const Game& g, const std::vector<double>& pi,
                             std::vector<std::string>* panels) {
  const int goals = g.num_goals(), w = g.width(), h = g.height(), S = g.num_states();
  const std::string& reg = a.key.regularizer;
  const ExactEval e = EvaluateExact(g, pi, g.max_steps());
  for (int goal = 0; goal < goals; ++goal) {
    const std::vector<double> cells = PolicyHeat(g, e, reg, goal);
    const std::string base = Cat("fig1_a", a.id, "_g", goal);
    std::ofstream heat(Data(base + "_heat.dat")), arrows(Data(base + "_arrows.dat"));
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const int s = y * w + x;
        heat << x << " " << y << " " << cells[s] << "\n";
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
    const std::string title = Cat(reg, " β=", BetaLabel(a.key.beta), ", goal ", goal, " (job ", a.id, ")");
    // A long label ("action/posterior ...") in the panel's font runs past its edges.
    panels->push_back(Cat("set title '", title, "'", title.size() > 34 ? " font ',8'" : "", "\nplot '",
                          Data(base + "_heat.dat"), "' u 1:2:3 w image notitle, '",
                          Data(base + "_arrows.dat"),
                          "' u 1:2:3:4 w vectors head filled size 0.08,20 lw 1.5 lc rgb 'black' notitle\n"));
  }
}

int Reporter::Figure1() {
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
      auto game = GameOf(a->config);
      if (!game.ok() || (*game)->has_keys()) continue;
      const Game& g = **game;
      goals = g.num_goals();
      w = g.width();
      h = g.height();
      Figure1Panels(*a, g, PolicyTable(policy), &panels);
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
int Reporter::Figure2() {
  std::set<std::string> regs;
  for (const auto& a : alices_) {
    if (a.best == nullptr) continue;
    regs.insert(Panel(a.key, mixed_iir_));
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
          const std::string r = Panel(a.key, mixed_iir_);
          if (r != reg || a.best == nullptr) continue;
          std::vector<const v1::JobSummary*> bobs =
              best_only ? std::vector<const v1::JobSummary*>{a.best} : a.bobs;
          std::vector<Series> series;
          for (const auto* b : bobs) {
            if (!curves.contains(b->id()) && !Fetch(true, b->id(), &curves[b->id()])) continue;
            series.push_back(Curve(curves[b->id()], row == 0 ? "normalized_length" : "alice_beats_bob",
                                   row == 0 ? 1.0 : 100.0));
          }
          const Series line = MeanCurve(series);
          const std::vector<double>& grid = line.x;
          const std::vector<double>& mean = line.y;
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
        gp << (row == 0 ? "set ylabel 'Bob steps per reward / Alice''s (log)'\nset logscale y\nset yrange "
                          "[0.8:10]\n"
                        : "set ylabel '% episodes Alice beats Bob'\nunset logscale y\nset yrange [0:100]\n");
        gp << plot.str() << "\n";
      }
    }
    rc |= Gnuplot(best_only ? "fig2_best" : "fig2_mean", gp.str(), 520 * static_cast<int>(regs.size()), 720);
  }
  return rc;
}

// Figure 3: keydoor Alices' key choice during training, and Bob's beats-or-ties rate.
int Reporter::Figure3() {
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
    std::vector<std::pair<Series, Series>> curves;
    for (const Alice* a : list) {
      json c;
      if (!Fetch(true, a->id, &c)) continue;
      curves.emplace_back(Curve(c, "master_key", 100.0), Curve(c, "own_key", 100.0));
    }
    const KeyChoice keys = MeanKeyChoice(curves);
    const std::vector<double>&grid = keys.step, &m = keys.master, &o = keys.own;
    const std::string file = Data(Cat("fig3_keys_", bar, ".dat"));
    std::ofstream d(file);
    for (size_t i = 0; i < grid.size(); ++i) d << grid[i] << " " << m[i] << " " << o[i] << "\n";
    left << (left.tellp() > 0 ? ", " : "plot ") << "'" << file << "' u 1:2 w l lw 2 lc rgb '"
         << Color(key.beta) << "' dt " << (key.info_in_return ? 1 : 2) << " title '" << Label(key, mixed_iir_)
         << "'";
    // Bars: Bob's beats-or-ties (mean over Bobs), master-key Alices apart.
    for (const bool master : {false, true}) {
      const std::vector<double> v = BeatsOrTiesPerAlice(list, master);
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

}  // namespace tells::report
