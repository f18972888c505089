// Dense Adam over a flat float parameter vector, one step per call.
//
// "Dense" as in TensorFlow's AdamOptimizer on dense tensors: every parameter's moments
// decay on every step, whether or not its gradient is zero. The update uses TensorFlow's
// form (Kingma & Ba, section 2, last paragraph):
//   lr_t = lr * sqrt(1 - beta2^t) / (1 - beta1^t)
//   m = beta1 m + (1 - beta1) g;  v = beta2 v + (1 - beta2) g^2;  p -= lr_t m / (sqrt(v) + eps)
// Moments below 1e-30 are flushed to zero: they would otherwise decay into subnormal
// floats, which are ~50x slower on x86, and their effect on p is below 1e-20.
//
// The kernel uses only IEEE add, multiply, divide and sqrt, element by element, so its
// result does not depend on the vector width the CPU dispatches to.
#pragma once

#include <cstdint>
#include <vector>

namespace tells {

struct AdamConfig {
  double lr = 1e-3;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-8;
};

class Adam {
 public:
  Adam(int num_params, const AdamConfig& config);

  // One step on params[0..n) with gradient grad[0..n) (of the loss to minimise); leaves
  // grad all zero, ready for the next sparse accumulation.
  void StepAndClear(float* params, float* grad);
  int64_t steps() const { return t_; }

 private:
  AdamConfig config_;
  std::vector<float> m_;
  std::vector<float> v_;
  double beta1_pow_ = 1.0;
  double beta2_pow_ = 1.0;
  int64_t t_ = 0;
};

}  // namespace tells
