// The numbers behind `tells report`'s figures (report_internal.h), apart from how they
// are drawn: gnuplot's files and the dashboard's charts read the same series.
#include <algorithm>
#include <cmath>

#include "client/report_internal.h"

namespace tells::report {

double LastStep(const std::vector<Series>& curves) {
  double max_step = 0;
  for (const auto& c : curves) {
    if (!c.x.empty()) max_step = std::max(max_step, c.x.back());
  }
  return max_step;
}

Series MeanCurve(const std::vector<Series>& curves) { return MeanCurve(curves, LastStep(curves)); }

Series MeanCurve(const std::vector<Series>& curves, double max_step) {
  Series line;
  for (int i = 0; i <= 200; ++i) line.x.push_back(max_step * i / 200.0);
  line.y.assign(line.x.size(), 0.0);
  for (const auto& c : curves) {
    const auto v = Interpolate(c.x, c.y, line.x);
    for (size_t i = 0; i < v.size(); ++i) line.y[i] += v[i] / static_cast<double>(curves.size());
  }
  return line;
}

KeyChoice MeanKeyChoice(const std::vector<std::pair<Series, Series>>& curves) {
  double max_step = 0;
  for (const auto& [master, own] : curves) {
    if (!master.x.empty()) max_step = std::max(max_step, master.x.back());
  }
  KeyChoice k;
  for (int i = 0; i <= 50; ++i) k.step.push_back(max_step * i / 50.0);
  k.master.assign(k.step.size(), 0.0);
  k.own.assign(k.step.size(), 0.0);
  for (const auto& [master, own] : curves) {
    const auto mv = BinnedMean(master.x, master.y, k.step), ov = BinnedMean(own.x, own.y, k.step);
    for (size_t i = 0; i < k.step.size(); ++i) {
      k.master[i] += mv[i] / static_cast<double>(curves.size());
      k.own[i] += ov[i] / static_cast<double>(curves.size());
    }
  }
  return k;
}

Band ObservedBand(const std::vector<Series>& curves) {
  std::vector<std::vector<double>> held;
  for (const Series& s : curves) {
    if (s.y.empty()) continue;
    std::vector<double> y(kMaxObservedSteps, s.y.back());
    std::copy_n(s.y.begin(), std::min(s.y.size(), kMaxObservedSteps), y.begin());
    held.push_back(std::move(y));
  }
  Band band;
  if (held.empty()) return band;
  for (size_t t = 0; t < kMaxObservedSteps; ++t) {
    std::vector<double> v;
    v.reserve(held.size());
    for (const auto& y : held) v.push_back(y[t]);
    const auto [mean, sd] = MeanStd(v);
    band.mean.push_back(mean);
    band.std.push_back(sd);
  }
  return band;
}

bool TookMasterKey(const Alice& a) {
  return a.m.contains("exact_master_key_rate") && a.m.at("exact_master_key_rate") > 0.5;
}

std::vector<double> BeatsOrTiesPerAlice(const std::vector<const Alice*>& list, bool master) {
  std::vector<double> v;
  for (const Alice* a : list) {
    if (TookMasterKey(*a) != master || a->bobs.empty()) continue;
    double s = 0.0;
    for (const auto* b : a->bobs) s += b->metrics().at("bob_beats_or_ties");
    v.push_back(100.0 * s / static_cast<double>(a->bobs.size()));
  }
  return v;
}

std::vector<double> PolicyHeat(const Game& g, const ExactEval& e, const std::string& regularizer, int goal) {
  const int goals = g.num_goals(), cells = g.num_cells(), S = g.num_states();
  std::vector<double> heat(cells, 0.0);
  for (int s = 0; s < cells; ++s) {
    if (regularizer == "state") {
      double marginal = 0.0;
      for (int k = 0; k < goals; ++k) marginal += e.state_occupancy[k * S + s] / goals;
      const double q = e.state_occupancy[goal * S + s];
      heat[s] = q > 0 && marginal > 0 ? std::log2(q / marginal) : 0.0;
    } else {
      heat[s] = e.kl_bits[goal * S + s];
    }
  }
  return heat;
}

}  // namespace tells::report
