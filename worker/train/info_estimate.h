// The training-time information estimates (docs/model.md, "Metrics").
//
// StateCounts are Algorithm 2's empirical counts N_g(s), starting at 1; they give
// p_emp(s|g), p_emp(s) and p_emp(g|s) exactly as the paper writes them.
// InfoEstimate averages, per goal, the KL[pi_g || pi_0] of each state Alice acted in and
// the log2 p_emp(s|g)/p_emp(s) of each state she visited (s_0..s_T), then weights the
// goals by the prior: the same normalisation as the exact values of exact.h, so that for
// a fixed policy the estimates converge to them.
#pragma once

#include <cstddef>
#include <vector>

namespace tells {

class StateCounts {
 public:
  StateCounts(int goals, int states);

  void Add(int goal, int state);
  // p_emp(s | g) / p_emp(s).
  double Ratio(int goal, int state) const {
    return (n_[goal * states_ + state] / n_goal_[goal]) / (n_state_[state] / n_total_);
  }
  // p_emp(g | s) = rho(g) p_emp(s | g) / p_emp(s).
  double Posterior(double rho, int goal, int state) const { return rho * Ratio(goal, state); }

 private:
  int states_;
  std::vector<double> n_;
  std::vector<double> n_goal_;
  std::vector<double> n_state_;
  double n_total_;
};

class InfoEstimate {
 public:
  explicit InfoEstimate(int goals) : kl_(goals), steps_(goals), ratio_(goals), visits_(goals) {}

  // One episode's sums: KL (bits) over the `steps` states acted in, log2 ratio over the
  // `visits` states visited.
  void Add(int goal, double kl_sum, int steps, double ratio_sum, int visits);
  double ActionBits(const std::vector<double>& rho) const;
  double StateBits(const std::vector<double>& rho) const;

 private:
  std::vector<double> kl_, steps_, ratio_, visits_;
};

}  // namespace tells
