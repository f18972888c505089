// Bob's hand-derived gradients (head, dense layer, GRU through the prefix) against
// central finite differences of the loss, in double; and the float instantiation used
// for training against the double one.
#include "worker/train/bob_net.h"

#include <gtest/gtest.h>

#include <vector>

namespace tells {
namespace {

constexpr int kAliceStates = 6;
constexpr int kBobStates = 4;
constexpr int kHidden = 16;
constexpr int D = kAliceStates * kNumActions;

struct Transition {
  std::vector<int> inputs;
  int bob_state, action;
  double advantage, target;
};

Transition RandomTransition(Rng& rng, int length) {
  Transition t;
  for (int i = 0; i < length; ++i) t.inputs.push_back(static_cast<int>(rng.Below(D)));
  t.bob_state = static_cast<int>(rng.Below(kBobStates));
  t.action = static_cast<int>(rng.Below(kNumActions));
  t.advantage = rng.Normal();
  t.target = rng.Normal();
  return t;
}

template <class T>
std::vector<T> AnalyticGrad(const BobNet<T>& net, const std::vector<T>& params, const Transition& t,
                            double eta, double vw) {
  std::vector<GruCache> prefix(t.inputs.size());
  T h = T(0);
  for (size_t i = 0; i < t.inputs.size(); ++i) h = net.GruStep(params.data(), h, t.inputs[i], &prefix[i]);
  std::vector<T> work(2 * net.hidden());
  T logp[kNumActions], p[kNumActions];
  const T v = net.Head(params.data(), h, t.bob_state, work.data(), logp, p);
  std::vector<T> grad(params.size(), T(0));
  net.Backward(params.data(), prefix, h, t.bob_state, work.data(), logp, p, t.action, t.advantage, t.target,
               v, eta, vw, grad.data());
  return grad;
}

TEST(BobGrad, MatchesFiniteDifferencesThroughTheGruPrefix) {
  const BobNet<double> net(D, kBobStates, kHidden);
  Rng rng(17);
  for (int length : {1, 3, 12}) {
    std::vector<double> params(net.num_params());
    net.Init(rng, params.data());
    // Move off the initialisation so that every gate and ReLU is in a generic regime.
    for (double& p : params) p += 0.3 * rng.Normal();
    const Transition t = RandomTransition(rng, length);
    const double eta = 0.2, vw = 0.5;
    const std::vector<double> grad = AnalyticGrad(net, params, t, eta, vw);
    const double h = 1e-6;
    int checked = 0;
    for (int i = 0; i < net.num_params(); ++i) {
      std::vector<double> up = params, down = params;
      up[i] += h;
      down[i] -= h;
      const double fd =
          (net.Loss(up.data(), t.inputs, t.bob_state, t.action, t.advantage, t.target, eta, vw) -
           net.Loss(down.data(), t.inputs, t.bob_state, t.action, t.advantage, t.target, eta, vw)) /
          (2 * h);
      // Away from ReLU kinks the central difference is accurate to ~1e-8.
      EXPECT_NEAR(grad[i], fd, 1e-6 + 1e-5 * std::abs(fd)) << "length " << length << " param " << i;
      checked += fd != 0.0;
    }
    EXPECT_GT(checked, kHidden * kNumActions) << "most of the head must be exercised";
  }
}

TEST(BobGrad, GruInputGradientOnlyOnSeenInputs) {
  const BobNet<double> net(D, kBobStates, kHidden);
  Rng rng(3);
  std::vector<double> params(net.num_params());
  net.Init(rng, params.data());
  const Transition t = RandomTransition(rng, 4);
  const std::vector<double> grad = AnalyticGrad(net, params, t, 0.1, 0.5);
  for (int x = 0; x < D; ++x) {
    const bool seen = std::find(t.inputs.begin(), t.inputs.end(), x) != t.inputs.end();
    if (!seen) {
      EXPECT_EQ(grad[x], 0.0);
      EXPECT_EQ(grad[D + x], 0.0);
      EXPECT_EQ(grad[2 * D + x], 0.0);
    }
  }
}

TEST(BobGrad, FloatTrainingPathAgreesWithDouble) {
  const BobNet<double> dnet(D, kBobStates, kHidden);
  const BobNet<float> fnet(D, kBobStates, kHidden);
  Rng rng(23);
  std::vector<double> dparams(dnet.num_params());
  dnet.Init(rng, dparams.data());
  std::vector<float> fparams(dparams.begin(), dparams.end());
  std::vector<double> exact(dparams.begin(), dparams.end());  // the floats, widened
  for (size_t i = 0; i < exact.size(); ++i) exact[i] = fparams[i];
  const Transition t = RandomTransition(rng, 8);
  const auto gd = AnalyticGrad(dnet, exact, t, 0.3, 0.5);
  const auto gf = AnalyticGrad(fnet, fparams, t, 0.3, 0.5);
  double scale = 0.0;
  for (double g : gd) scale = std::max(scale, std::abs(g));
  for (size_t i = 0; i < gd.size(); ++i) EXPECT_NEAR(gf[i], gd[i], 1e-5 * scale + 1e-7) << i;
}

TEST(BobNet, InitialisationAsSpecified) {
  const BobNet<double> net(D, kBobStates, 128);
  Rng rng(1);
  std::vector<double> p(net.num_params());
  net.Init(rng, p.data());
  // GRU biases: gates 1.0, candidate 0.
  EXPECT_EQ(p[3 * D + 3], 1.0);
  EXPECT_EQ(p[3 * D + 4], 1.0);
  EXPECT_EQ(p[3 * D + 5], 0.0);
  // Glorot-uniform gate kernel within its limit.
  const double limit = std::sqrt(6.0 / (D + 3));
  for (int i = 0; i < 2 * D; ++i) EXPECT_LE(std::abs(p[i]), limit);
  // He-normal W1: std sqrt(2 / fan_in), truncated at 2 (pre-scaling) standard deviations.
  const int w1 = 3 * D + 6;
  const int n1 = (1 + kBobStates) * 128;
  double s2 = 0.0, mx = 0.0;
  for (int i = w1; i < w1 + n1; ++i) {
    s2 += p[i] * p[i];
    mx = std::max(mx, std::abs(p[i]));
  }
  const double he = std::sqrt(2.0 / (1 + kBobStates));
  EXPECT_NEAR(std::sqrt(s2 / n1), he, 0.1 * he);
  EXPECT_LE(mx, 2.0 * he / 0.87962566103423978 + 1e-12);
}

}  // namespace
}  // namespace tells
