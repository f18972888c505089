// Bob's network (docs/model.md): a GRU with a scalar state reads Alice's (state, action) one-hot;
// its output z_t, concatenated with the one-hot of Bob's own state, feeds Dense(H, ReLU)
// with a softmax policy head (kNumActions) and a linear value head.
//
// Every gradient is derived by hand; tests/unit/bob_grad_test.cc checks them against
// finite differences. T is the scalar type of parameters and arithmetic: float for
// training (as the authors' TensorFlow code), double for the gradient check.
//
// Parameter layout (one flat vector, so that Adam runs over it densely):
//   gru:    Wr[D] Wu[D] Wc[D] | wr_h wu_h wc_h | br bu bc        D = |S_alice| * |A|
//   dense:  W1[(1 + |S_bob|) rows][H] (row 0 multiplies z) | b1[H]
//   heads:  Wh[H][A + 1] (columns 0..A-1 policy, A value) | bh[A + 1]
// The GRU is TF1's GRUCell with one unit: r, u = sigmoid(W [x, h] + b), b = 1.0;
// c = tanh(Wc [x, r h] + bc); h' = u h + (1 - u) c.
//
// Thread-safety: a BobNet is an immutable description; the parameter and gradient
// buffers belong to the caller.
#pragma once

#include <span>
#include <vector>

#include "common/game/game.h"
#include "worker/train/rng.h"

namespace tells {

struct GruCache {
  int x = 0;
  double h_prev = 0.0, r = 0.0, u = 0.0, c = 0.0;
};

template <class T>
class BobNet {
 public:
  BobNet(int alice_inputs, int bob_states, int hidden);

  int num_params() const { return n_params_; }
  int hidden() const { return hidden_; }
  // He-normal (truncated) for W1, Glorot-uniform for GRU kernels and heads, gate bias 1.
  void Init(Rng& rng, T* params) const;

  // One GRU step from h_prev on input index x; fills *cache (if non-null), returns h.
  T GruStep(const T* params, T h_prev, int x, GruCache* cache) const;

  // Head forward. `work` must hold 2 * hidden values (pre-activation and activation).
  // Writes log-probabilities and probabilities (kNumActions) and returns the value.
  T Head(const T* params, T z, int bob_state, T* work, T* logp, T* p) const;

  // d loss / d params for loss = -adv log pi(a) - eta H[pi] + w (V - target)^2 at the last
  // step of `prefix`, accumulated into grad. `work` and `p`/`logp` come from Head() on the
  // same params. Touches only the gradient entries the transition reaches.
  void Backward(const T* params, std::span<const GruCache> prefix, T z, int bob_state, const T* work,
                const T* logp, const T* p, int action, double advantage, double target, T value, double eta,
                double value_weight, T* grad) const;

  // The full per-transition loss from scratch (GRU over `inputs`, then the head), for tests.
  double Loss(const T* params, std::span<const int> inputs, int bob_state, int action, double advantage,
              double target, double eta, double value_weight) const;

 private:
  int d_;   // alice inputs
  int sb_;  // bob states
  int hidden_;
  int o_gru_s_;  // wr_h
  int o_w1_;
  int o_b1_;
  int o_wh_;
  int o_bh_;
  int n_params_;
};

extern template class BobNet<float>;
extern template class BobNet<double>;

}  // namespace tells
