#include "worker/train/alice_loss.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "common/game/det_math.h"

namespace tells {

double AliceTransitionLoss(std::span<const double> logits, double value, const TransitionTerms& t,
                           double* dlogits, double* dvalue) {
  constexpr int A = kNumActions;
  const int G = t.num_goals;
  const int g = t.goal;
  double p[kMaxGoals][A];
  double logp[kMaxGoals][A];
  for (int h = 0; h < G; ++h) Softmax(&logits[h * A], A, p[h], logp[h]);

  double entropy = 0.0;
  for (int a = 0; a < A; ++a) entropy -= p[g][a] * logp[g][a];

  double loss = -t.advantage * logp[g][t.action] - t.eta * entropy +
                t.value_weight * (value - t.target) * (value - t.target);

  double q[A] = {0, 0, 0, 0, 0};
  double logq[A];
  const bool with_kl = t.beta_kl != 0.0;
  if (with_kl) {
    for (int h = 0; h < G; ++h) {
      for (int a = 0; a < A; ++a) q[a] += t.rho[h] * p[h][a];
    }
    double kl = 0.0;
    for (int a = 0; a < A; ++a) {
      logq[a] = dmath::Log(q[a]);
      kl += p[g][a] * (logp[g][a] - logq[a]);
    }
    loss -= t.beta_kl * kl / std::numbers::ln2;
  }
  if (t.cf_coef != nullptr) {
    for (int h = 0; h < G; ++h) {
      if (h != g) loss += t.cf_coef[h] * logp[h][t.action];
    }
  }

  if (dvalue != nullptr) *dvalue = 2.0 * t.value_weight * (value - t.target);
  if (dlogits == nullptr) return loss;

  for (int h = 0; h < G; ++h) {
    // d loss / d pi_h(a) from the KL term, then through the softmax Jacobian; the other
    // terms are written directly in logit space.
    double dp[A] = {0, 0, 0, 0, 0};
    if (with_kl) {
      const double c = -t.beta_kl / std::numbers::ln2;
      for (int a = 0; a < A; ++a) {
        // d KL / d pi_h(a) = [h == g](log p_a - log q_a + 1) - rho_h p_a / q_a; the +1 is
        // constant over a and cancels in the softmax Jacobian.
        double d = -t.rho[h] * p[g][a] / q[a];
        if (h == g) d += logp[g][a] - logq[a];
        dp[a] = c * d;
      }
    }
    double mean = 0.0;
    for (int a = 0; a < A; ++a) mean += p[h][a] * dp[a];
    double* out = dlogits + h * A;
    for (int a = 0; a < A; ++a) out[a] = p[h][a] * (dp[a] - mean);
    if (h == g) {
      for (int a = 0; a < A; ++a) {
        const double onehot = a == t.action ? 1.0 : 0.0;
        out[a] += -t.advantage * (onehot - p[g][a]);
        out[a] += t.eta * p[g][a] * (logp[g][a] + entropy);
      }
    } else if (t.cf_coef != nullptr) {
      for (int a = 0; a < A; ++a) {
        const double onehot = a == t.action ? 1.0 : 0.0;
        out[a] += t.cf_coef[h] * (onehot - p[h][a]);
      }
    }
  }
  return loss;
}

}  // namespace tells
