#include "worker/train/adam.h"

#include <cmath>

namespace tells {
namespace {

// The clones' resolver runs while the program is being relocated, before a thread
// sanitizer is set up, and would crash instrumented: a -fsanitize=thread build (tests
// only, see the README) has the portable kernel alone.
#if defined(__SANITIZE_THREAD__)
#define TELLS_KERNEL_CLONES
#else
#define TELLS_KERNEL_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#endif

TELLS_KERNEL_CLONES void AdamKernel(float* __restrict p, float* __restrict m, float* __restrict v,
                                    float* __restrict g, int n, float b1, float b2, float lr_t, float eps) {
  const float c1 = 1.0f - b1;
  const float c2 = 1.0f - b2;
  const float tiny = 1e-30f;
  for (int i = 0; i < n; ++i) {
    const float gi = g[i];
    g[i] = 0.0f;
    float mi = b1 * m[i] + c1 * gi;
    float vi = b2 * v[i] + c2 * (gi * gi);
    mi = std::fabs(mi) < tiny ? 0.0f : mi;
    vi = vi < tiny ? 0.0f : vi;
    m[i] = mi;
    v[i] = vi;
    p[i] = p[i] - lr_t * mi / (std::sqrt(vi) + eps);
  }
}

}  // namespace

Adam::Adam(int num_params, const AdamConfig& config)
    : config_(config), m_(num_params, 0.0f), v_(num_params, 0.0f) {}

void Adam::StepAndClear(float* params, float* grad) {
  ++t_;
  beta1_pow_ *= config_.beta1;
  beta2_pow_ *= config_.beta2;
  const double lr_t = config_.lr * std::sqrt(1.0 - beta2_pow_) / (1.0 - beta1_pow_);
  AdamKernel(params, m_.data(), v_.data(), grad, static_cast<int>(m_.size()),
             static_cast<float>(config_.beta1), static_cast<float>(config_.beta2), static_cast<float>(lr_t),
             static_cast<float>(config_.eps));
}

}  // namespace tells
