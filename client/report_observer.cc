// `tells report`'s pages on the ideal observer (report.h): figure 4 (what the observer
// reads over Alice's steps), observer.csv and the summary's section on the reference Bobs,
// with its checked statements, all beyond what the paper measured.
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "client/report_internal.h"
#include "common/base/strings.h"

namespace tells::report {

namespace fs = std::filesystem;

namespace {

// The table's columns: summary-row metrics, each mean ± std over Alices.
const std::vector<std::pair<std::string, std::string>>& ObserverColumns() {
  static const std::vector<std::pair<std::string, std::string>> columns = {
      {"observer_steps_to_90", "observer: steps to 90%"},
      {"observer_never_90", "never 90%"},
      {"bob_best_normalized_length", "trained Bob (best)"},
      {"bob_mean_normalized_length", "trained Bob (mean)"},
      {"bayes_normalized_length", "Bayes Bob"},
      {"oracle_normalized_length", "oracle Bob"},
      {"bob_best_alice_beats_bob", "Alice beats trained Bob (best)"},
      {"bob_mean_alice_beats_bob", "Alice beats trained Bob (mean)"},
      {"bayes_alice_beats_bob", "Alice beats Bayes Bob"},
      {"oracle_alice_beats_bob", "Alice beats oracle"},
      {"bob_over_bayes", "trained / Bayes"},
  };
  return columns;
}

// A statement of our own holds or does not; the paper's claims are reproduced or not.
std::string AsStatement(std::string verdict) {
  if (verdict == "**reproduced**") return "**holds**";
  if (verdict == "**not reproduced**") return "**does not hold**";
  return verdict;
}

}  // namespace

// Figure 4: p(true goal) and I(G; prefix) over Alice's steps, mean ± std over Alices by beta.
int Reporter::Figure4() {
  std::vector<std::string> panels;
  std::map<std::string, std::map<GroupKey, std::vector<const Alice*>>> groups;
  for (const auto& a : alices_) {
    if (a.observer == nullptr) continue;
    const std::string panel = Panel(a.key, mixed_iir_);
    if (!groups.contains(panel)) panels.push_back(panel);
    groups[panel][a.key].push_back(&a);
  }
  if (panels.empty()) return 0;
  fs::create_directories(fs::path(out_) / "data");
  std::map<int64_t, json> fetched;  // observer job -> its curves, read once for both rows
  for (const auto& a : alices_) {
    if (a.observer != nullptr && !Fetch(true, a.observer->id(), &fetched[a.observer->id()]))
      fetched.erase(a.observer->id());
  }
  std::ostringstream gp;
  gp << "set multiplot layout 2," << panels.size()
     << " title 'What an ideal observer reads from Alice (mean ± std over Alices)'\n"
     << "set key bottom right font ',9'\nset grid\nset xlabel \"Alice's steps observed\"\nset xrange [0:"
     << kMaxObservedSteps - 1 << "]\nset style fill transparent solid 0.15 noborder\n";
  for (int row = 0; row < 2; ++row) {
    for (size_t p = 0; p < panels.size(); ++p) {
      std::ostringstream plot;
      int k = 0;
      for (const auto& [key, list] : groups[panels[p]]) {
        std::vector<Series> curves;
        for (const Alice* a : list) {
          const auto c = fetched.find(a->observer->id());
          if (c != fetched.end())
            curves.push_back(Curve(c->second, row == 0 ? "observer_p_true" : "observer_bits"));
        }
        const Band band = ObservedBand(curves);
        if (band.mean.empty()) continue;
        const std::string file = Data(Cat("fig4_", p, "_", row, "_", k++, ".dat"));
        std::ofstream d(file);
        for (size_t t = 0; t < band.mean.size(); ++t)
          d << t << " " << band.mean[t] << " " << band.std[t] << "\n";
        const std::string color = Color(key.beta);
        plot << (plot.tellp() > 0 ? ", " : "plot ") << "'" << file
             << "' u 1:($2-$3):($2+$3) w filledcurves lc rgb '" << color
             << "' notitle, '' u 1:2 w lp lw 2 pt 7 ps 0.5 lc rgb '" << color
             << "' title 'β=" << BetaLabel(key.beta) << "'";
      }
      gp << "set title '" << panels[p] << "'\n"
         << (row == 0 ? "set ylabel 'p(true goal | her moves)'\nset yrange [0.4:1.02]\n"
                      : "set ylabel 'I(G; her moves) (bits)'\nset yrange [0:1.05]\n")
         << plot.str() << "\n";
    }
  }
  return Gnuplot("fig4_observer", gp.str(), 520 * static_cast<int>(panels.size()), 760);
}

void Reporter::WriteObserverCsv(const std::vector<Row>& rows) const {
  std::ofstream csv(fs::path(out_) / "observer.csv");
  csv << "game,regularizer,info_in_return,beta,alices";
  for (const auto& [m, title] : ObserverColumns()) csv << "," << m << "_mean," << m << "_std";
  csv << "\n";
  for (const auto& r : rows) {
    if (!r.stats.contains("observer_steps_to_90")) continue;
    csv << r.key.game << "," << r.key.regularizer << "," << (r.key.info_in_return ? "true" : "false") << ","
        << r.key.beta << "," << r.n;
    for (const auto& [m, title] : ObserverColumns()) {
      auto it = r.stats.find(m);
      csv << "," << (it == r.stats.end() ? "" : FormatNumber(it->second.first)) << ","
          << (it == r.stats.end() ? "" : FormatNumber(it->second.second));
    }
    csv << "\n";
  }
}

void Reporter::ObserverSection(const std::vector<Row>& rows, std::ostream& md) {
  if (std::none_of(rows.begin(), rows.end(),
                   [](const Row& r) { return r.stats.contains("observer_steps_to_90"); }))
    return;
  WriteObserverCsv(rows);
  md << "\n## Beyond the paper: an ideal observer of Alice\n\n"
     << "From each Alice's frozen policy, on 10,000 seeded episodes: the first step at which an observer "
        "who knows her policy is 90% sure of her goal, and two Bobs that need no training, one told the "
        "goal (oracle) and one acting on the observer's posterior (Bayes). Normalized lengths as for "
        "trained Bobs; trained / Bayes is the trained Bobs' mean over the Bayes Bob's.\n\n";
  md << "| game | regularizer | info in return | beta | Alices |";
  for (const auto& [m, title] : ObserverColumns()) md << " " << title << " |";
  md << "\n|---|---|---|---|---|";
  for (size_t i = 0; i < ObserverColumns().size(); ++i) md << "---|";
  md << "\n";
  for (const auto& r : rows) {
    if (!r.stats.contains("observer_steps_to_90")) continue;
    md << "| " << r.key.game << " | " << r.key.regularizer << " | " << (r.key.info_in_return ? "yes" : "no")
       << " | " << BetaLabel(r.key.beta) << " | " << r.n << " |";
    for (const auto& [m, title] : ObserverColumns()) {
      auto it = r.stats.find(m);
      md << " " << (it == r.stats.end() ? "" : Cat(Num(it->second.first), " ± ", Num(it->second.second)))
         << " |";
    }
    md << "\n";
  }
  md << "\n### Checked statements (beyond the paper)\n\n";
  ObserverClaims(rows, md);
}

void Reporter::ObserverClaims(const std::vector<Row>& rows, std::ostream& md) {
  for (const std::string reg : {"action", "state"}) {
    const Row* s = Find(rows, "nav5x5", reg, +1, true);
    const Row* h = Find(rows, "nav5x5", reg, -1, true);
    if (s == nullptr || h == nullptr) continue;
    const double ts = Mean(s, "observer_steps_to_90"), th = Mean(h, "observer_steps_to_90");
    md << "- beyond the paper: nav5x5, " << reg
       << ": hiding Alices reveal their goal to the ideal observer later than sharing ones (steps to 90%): "
       << Num(th) << " (β<0) vs " << Num(ts)
       << " (β>0): " << AsStatement(Verdict({s, h}, false, !std::isnan(ts) && !std::isnan(th), th > ts))
       << "\n";
    const double bs = Mean(s, "bayes_normalized_length"), bh = Mean(h, "bayes_normalized_length");
    md << "- beyond the paper: nav5x5, " << reg
       << ": the Bayes Bob is slower against hiding Alices than against sharing ones: normalized length "
       << Num(bh) << " (β<0) vs " << Num(bs)
       << " (β>0): " << AsStatement(Verdict({s, h}, false, !std::isnan(bs) && !std::isnan(bh), bh > bs))
       << "\n";
  }
  for (const bool iir : {true, false}) {
    const Row* h = Find(rows, "keydoor", "action", -1, iir);
    if (h == nullptr) continue;
    std::vector<double> early, lead;
    for (const auto& a : alices_) {
      if (a.key.game != "keydoor" || a.key.info_in_return != iir || a.key.beta >= 0) continue;
      if (!a.m.contains("observer_read_before_end") || !a.m.contains("exact_master_key_rate") ||
          a.m.at("exact_master_key_rate") <= 0.5)
        continue;
      early.push_back(a.m.at("observer_read_before_end"));
      if (a.m.contains("observer_alice_length"))
        lead.push_back(a.m.at("observer_alice_length") - a.m.at("observer_steps_to_90"));
    }
    const double e = MeanStd(early).first;
    // Her episode's length less the step the observer is sure at (her length when never).
    md << "- beyond the paper: keydoor, " << (iir ? "info in the return" : "local KL gradient only")
       << ": master-key Alices keep the observer below 90% until they reach the door (share of episodes "
          "in which it is sure before her last step, at most 10%): "
       << Num(e) << " (n=" << early.size() << "; it is sure " << Num(MeanStd(lead).first, 2)
       << " of her steps before her end, on average): "
       << AsStatement(Verdict({h}, false, !early.empty(), e <= 0.1)) << "\n";
  }
}

}  // namespace tells::report
