// The deterministic elementary functions against the C library, in units in the last place.
#include "common/game/det_math.h"

#include <gtest/gtest.h>

#include <cmath>

#include "worker/train/rng.h"

namespace tells::dmath {
namespace {

double Ulps(double got, double want) {
  if (got == want) return 0.0;
  return std::abs(got - want) / (std::nextafter(std::abs(want), INFINITY) - std::abs(want));
}

TEST(DetMath, ExpWithinFourUlps) {
  Rng rng(1);
  double worst = 0.0;
  for (int i = 0; i < 200000; ++i) {
    const double x = (rng.Uniform() * 2.0 - 1.0) * 700.0 * (i % 2 ? 1.0 : 0.01);
    worst = std::max(worst, Ulps(Exp(x), std::exp(x)));
  }
  EXPECT_LE(worst, 4.0);
  EXPECT_EQ(Exp(0.0), 1.0);
  EXPECT_EQ(Exp(-800.0), 0.0);
  EXPECT_TRUE(std::isinf(Exp(800.0)));
  EXPECT_NEAR(Exp(-740.0) / std::exp(-740.0), 1.0, 1e-6);  // subnormal results
}

TEST(DetMath, LogWithinFourUlps) {
  Rng rng(2);
  double worst = 0.0;
  for (int i = 0; i < 200000; ++i) {
    const double x = Exp((rng.Uniform() * 2.0 - 1.0) * 700.0);
    worst = std::max(worst, Ulps(Log(x), std::log(x)));
  }
  EXPECT_LE(worst, 4.0);
  for (double x : {0.5, 0.9999999, 1.0000001, 1.5, 2.0, 1e-310}) {
    EXPECT_NEAR(Log(x), std::log(x), 4e-16 * std::max(1.0, std::abs(std::log(x)))) << x;
  }
  EXPECT_EQ(Log(1.0), 0.0);
  EXPECT_TRUE(std::isinf(Log(0.0)));
  EXPECT_TRUE(std::isnan(Log(-1.0)));
}

TEST(DetMath, TanhSigmoidPow) {
  for (double x = -30.0; x <= 30.0; x += 0.0137) {
    EXPECT_NEAR(Tanh(x), std::tanh(x), 4e-16 + 1e-15 * std::abs(std::tanh(x))) << x;
    EXPECT_NEAR(Sigmoid(x), 1.0 / (1.0 + std::exp(-x)), 1e-15) << x;
  }
  EXPECT_NEAR(Tanh(1e-5), std::tanh(1e-5), 1e-20);
  EXPECT_NEAR(Pow(0.01, 0.5), 0.1, 1e-15);
}

}  // namespace
}  // namespace tells::dmath
