#include "common/game/distributions.h"

#include <algorithm>
#include <numbers>

#include "common/game/det_math.h"

namespace tells {

void Softmax(const double* logits, int n, double* p, double* logp) {
  double mx = logits[0];
  for (int i = 1; i < n; ++i) mx = std::max(mx, logits[i]);
  double sum = 0.0;
  for (int i = 0; i < n; ++i) {
    p[i] = dmath::Exp(logits[i] - mx);
    sum += p[i];
  }
  const double log_sum = dmath::Log(sum);
  const double inv_sum = 1.0 / sum;
  for (int i = 0; i < n; ++i) {
    p[i] *= inv_sum;
    logp[i] = logits[i] - mx - log_sum;
  }
}

double KlBits(const double* p, const double* q) {
  double kl = 0.0;
  for (int a = 0; a < kNumActions; ++a) {
    if (p[a] > 0.0) kl += p[a] * (dmath::Log(p[a]) - dmath::Log(q[a]));
  }
  return kl / std::numbers::ln2;
}

}  // namespace tells
