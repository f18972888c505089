#include "worker/train/info_estimate.h"

namespace tells {

StateCounts::StateCounts(int goals, int states)
    : states_(states),
      n_(static_cast<size_t>(goals) * states, 1.0),
      n_goal_(goals, states),
      n_state_(states, goals),
      n_total_(static_cast<double>(goals) * states) {}

void StateCounts::Add(int goal, int state) {
  n_[goal * states_ + state] += 1.0;
  n_goal_[goal] += 1.0;
  n_state_[state] += 1.0;
  n_total_ += 1.0;
}

void InfoEstimate::Add(int goal, double kl_sum, int steps, double ratio_sum, int visits) {
  kl_[goal] += kl_sum;
  steps_[goal] += steps;
  ratio_[goal] += ratio_sum;
  visits_[goal] += visits;
}

double InfoEstimate::ActionBits(const std::vector<double>& rho) const {
  double out = 0.0;
  for (size_t g = 0; g < kl_.size(); ++g) {
    if (steps_[g] > 0) out += rho[g] * kl_[g] / steps_[g];
  }
  return out;
}

double InfoEstimate::StateBits(const std::vector<double>& rho) const {
  double out = 0.0;
  for (size_t g = 0; g < ratio_.size(); ++g) {
    if (visits_[g] > 0) out += rho[g] * ratio_[g] / visits_[g];
  }
  return out;
}

}  // namespace tells
