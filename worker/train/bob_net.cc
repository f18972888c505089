#include "worker/train/bob_net.h"

#include <cmath>

#include "common/game/det_math.h"

namespace tells {
namespace {

constexpr int A = kNumActions;

template <class T>
T Sigmoid(T x) {
  return static_cast<T>(dmath::Sigmoid(static_cast<double>(x)));
}

}  // namespace

template <class T>
BobNet<T>::BobNet(int alice_inputs, int bob_states, int hidden)
    : d_(alice_inputs), sb_(bob_states), hidden_(hidden) {
  o_gru_s_ = 3 * d_;
  o_w1_ = o_gru_s_ + 6;
  o_b1_ = o_w1_ + (1 + sb_) * hidden_;
  o_wh_ = o_b1_ + hidden_;
  o_bh_ = o_wh_ + hidden_ * (A + 1);
  n_params_ = o_bh_ + A + 1;
}

template <class T>
void BobNet<T>::Init(Rng& rng, T* params) const {
  auto uniform = [&](double limit) { return static_cast<T>(limit * (2.0 * rng.Uniform() - 1.0)); };
  const double gate_limit = std::sqrt(6.0 / (d_ + 1 + 2));
  const double cand_limit = std::sqrt(6.0 / (d_ + 1 + 1));
  for (int i = 0; i < 2 * d_; ++i) params[i] = uniform(gate_limit);
  for (int i = 2 * d_; i < 3 * d_; ++i) params[i] = uniform(cand_limit);
  T* s = params + o_gru_s_;
  s[0] = uniform(gate_limit);  // wr_h
  s[1] = uniform(gate_limit);  // wu_h
  s[2] = uniform(cand_limit);  // wc_h
  s[3] = T(1);                 // br
  s[4] = T(1);                 // bu
  s[5] = T(0);                 // bc
  // He normal, truncated at two standard deviations (TF's variance_scaling).
  const double he_std = std::sqrt(2.0 / (1 + sb_)) / 0.87962566103423978;
  for (int i = o_w1_; i < o_b1_; ++i) {
    double v = 0.0;
    do {
      v = rng.Normal();
    } while (std::fabs(v) > 2.0);
    params[i] = static_cast<T>(he_std * v);
  }
  for (int i = o_b1_; i < o_wh_; ++i) params[i] = T(0);
  const double pol_limit = std::sqrt(6.0 / (hidden_ + A));
  const double val_limit = std::sqrt(6.0 / (hidden_ + 1));
  for (int j = 0; j < hidden_; ++j) {
    for (int a = 0; a <= A; ++a) params[o_wh_ + j * (A + 1) + a] = uniform(a < A ? pol_limit : val_limit);
  }
  for (int a = 0; a <= A; ++a) params[o_bh_ + a] = T(0);
}

template <class T>
T BobNet<T>::GruStep(const T* params, T h_prev, int x, GruCache* cache) const {
  const T* s = params + o_gru_s_;
  const T r = Sigmoid<T>(params[x] + s[0] * h_prev + s[3]);
  const T u = Sigmoid<T>(params[d_ + x] + s[1] * h_prev + s[4]);
  const T c =
      static_cast<T>(dmath::Tanh(static_cast<double>(params[2 * d_ + x] + s[2] * (r * h_prev) + s[5])));
  const T h = u * h_prev + (T(1) - u) * c;
  if (cache != nullptr) *cache = GruCache{x, h_prev, r, u, c};
  return h;
}

template <class T>
T BobNet<T>::Head(const T* params, T z, int bob_state, T* work, T* logp, T* p) const {
  const int H = hidden_;
  const T* wz = params + o_w1_;
  const T* ws = params + o_w1_ + (1 + bob_state) * H;
  const T* b1 = params + o_b1_;
  T* pre = work;
  T* act = work + H;
  for (int j = 0; j < H; ++j) {
    pre[j] = wz[j] * z + ws[j] + b1[j];
    act[j] = pre[j] > T(0) ? pre[j] : T(0);
  }
  // out = bh + sum_j act[j] * Wh[j][:]: A + 1 independent accumulations over j.
  T out[A + 1];
  for (int a = 0; a <= A; ++a) out[a] = params[o_bh_ + a];
  const T* wh = params + o_wh_;
  for (int j = 0; j < H; ++j) {
    const T aj = act[j];
    for (int a = 0; a <= A; ++a) out[a] += aj * wh[j * (A + 1) + a];
  }
  T mx = out[0];
  for (int a = 1; a < A; ++a) mx = out[a] > mx ? out[a] : mx;
  T sum = T(0);
  for (int a = 0; a < A; ++a) {
    p[a] = static_cast<T>(dmath::Exp(static_cast<double>(out[a] - mx)));
    sum += p[a];
  }
  const T log_sum = static_cast<T>(dmath::Log(static_cast<double>(sum)));
  for (int a = 0; a < A; ++a) {
    p[a] /= sum;
    logp[a] = out[a] - mx - log_sum;
  }
  return out[A];
}

template <class T>
void BobNet<T>::Backward(const T* params, std::span<const GruCache> prefix, T z, int bob_state, const T* work,
                         const T* logp, const T* p, int action, double advantage, double target, T value,
                         double eta, double value_weight, T* grad) const {
  const int H = hidden_;
  // d loss / d head outputs.
  T entropy = T(0);
  for (int a = 0; a < A; ++a) entropy -= p[a] * logp[a];
  T dout[A + 1];
  for (int a = 0; a < A; ++a) {
    const T onehot = a == action ? T(1) : T(0);
    dout[a] = static_cast<T>(-advantage) * (onehot - p[a]) + static_cast<T>(eta) * p[a] * (logp[a] + entropy);
  }
  dout[A] = static_cast<T>(2.0 * value_weight) * (value - static_cast<T>(target));

  const T* pre = work;
  const T* act = work + H;
  const T* wh = params + o_wh_;
  const T* wz = params + o_w1_;
  T* gwh = grad + o_wh_;
  T* gwz = grad + o_w1_;
  T* gws = grad + o_w1_ + (1 + bob_state) * H;
  T* gb1 = grad + o_b1_;
  for (int a = 0; a <= A; ++a) grad[o_bh_ + a] += dout[a];
  // Four partial sums for dz keep the reduction short and its order fixed.
  T dz4[4] = {T(0), T(0), T(0), T(0)};
  for (int j = 0; j < H; ++j) {
    T dact = T(0);
    for (int a = 0; a <= A; ++a) {
      gwh[j * (A + 1) + a] += act[j] * dout[a];
      dact += wh[j * (A + 1) + a] * dout[a];
    }
    const T dpre = pre[j] > T(0) ? dact : T(0);
    gwz[j] += z * dpre;
    gws[j] += dpre;
    gb1[j] += dpre;
    dz4[j & 3] += wz[j] * dpre;
  }
  T dh = (dz4[0] + dz4[1]) + (dz4[2] + dz4[3]);

  // Back through the GRU prefix, newest step first.
  const T* s = params + o_gru_s_;
  T* gs = grad + o_gru_s_;
  for (size_t k = prefix.size(); k-- > 0;) {
    const GruCache& cc = prefix[k];
    const T h = static_cast<T>(cc.h_prev);
    const T r = static_cast<T>(cc.r);
    const T u = static_cast<T>(cc.u);
    const T c = static_cast<T>(cc.c);
    const T du = dh * (h - c);
    const T dc = dh * (T(1) - u);
    T dh_prev = dh * u;
    const T dac = dc * (T(1) - c * c);
    grad[2 * d_ + cc.x] += dac;
    gs[2] += dac * (r * h);
    gs[5] += dac;
    const T drh = dac * s[2];
    const T dr = drh * h;
    dh_prev += drh * r;
    const T dau = du * u * (T(1) - u);
    grad[d_ + cc.x] += dau;
    gs[1] += dau * h;
    gs[4] += dau;
    dh_prev += dau * s[1];
    const T dar = dr * r * (T(1) - r);
    grad[cc.x] += dar;
    gs[0] += dar * h;
    gs[3] += dar;
    dh_prev += dar * s[0];
    dh = dh_prev;
  }
}

template <class T>
double BobNet<T>::Loss(const T* params, std::span<const int> inputs, int bob_state, int action,
                       double advantage, double target, double eta, double value_weight) const {
  T h = T(0);
  for (int x : inputs) h = GruStep(params, h, x, nullptr);
  std::vector<T> work(2 * hidden_);
  T logp[A];
  T p[A];
  const T v = Head(params, h, bob_state, work.data(), logp, p);
  double entropy = 0.0;
  for (int a = 0; a < A; ++a) entropy -= static_cast<double>(p[a]) * logp[a];
  const double dv = static_cast<double>(v) - target;
  return -advantage * logp[action] - eta * entropy + value_weight * dv * dv;
}

template class BobNet<float>;
template class BobNet<double>;

}  // namespace tells
