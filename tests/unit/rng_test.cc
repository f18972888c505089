#include "worker/train/rng.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace tells {
namespace {

TEST(Rng, SameSeedSameStream) {
  Rng a(42), b(42), c(43), d(42, 1);
  bool differs_seed = false;
  bool differs_stream = false;
  for (int i = 0; i < 100; ++i) {
    const uint64_t x = a.Next();
    EXPECT_EQ(x, b.Next());
    differs_seed |= x != c.Next();
    differs_stream |= x != d.Next();
  }
  EXPECT_TRUE(differs_seed);
  EXPECT_TRUE(differs_stream);
}

TEST(Rng, KnownFirstValuesArePinned) {
  // Pins the generator: a change here changes every result and needs a new
  // kTrainingVersion (job.h).
  // The values are xoshiro256++ seeded through splitmix64 from seed 1, stream 0.
  Rng r(1);
  EXPECT_EQ(r.Next(), 14971601782005023387ULL);
  EXPECT_EQ(r.Next(), 13781649495232077965ULL);
}

TEST(Rng, UniformInUnitInterval) {
  Rng r(7);
  double sum = 0.0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const double u = r.Uniform();
    ASSERT_GE(u, 0.0);
    ASSERT_LT(u, 1.0);
    sum += u;
  }
  // Mean of n uniforms has sd 1/sqrt(12 n) ~ 6.5e-4; 5 sd tolerance.
  EXPECT_NEAR(sum / n, 0.5, 3.3e-3);
}

TEST(Rng, BelowIsUniform) {
  Rng r(9);
  const int k = 7;
  const int n = 70000;
  std::vector<int> counts(k, 0);
  for (int i = 0; i < n; ++i) {
    const uint32_t x = r.Below(k);
    ASSERT_LT(x, static_cast<uint32_t>(k));
    ++counts[x];
  }
  double chi2 = 0.0;
  for (int c : counts) chi2 += (c - n / k) * (c - n / k) / static_cast<double>(n / k);
  // 6 degrees of freedom: P(chi2 > 22.5) ~ 0.001.
  EXPECT_LT(chi2, 22.5);
}

TEST(Rng, NormalMoments) {
  Rng r(11);
  const int n = 200000;
  double s = 0.0, s2 = 0.0;
  for (int i = 0; i < n; ++i) {
    const double x = r.Normal();
    s += x;
    s2 += x * x;
  }
  EXPECT_NEAR(s / n, 0.0, 0.012);   // sd of the mean 2.2e-3
  EXPECT_NEAR(s2 / n, 1.0, 0.016);  // sd of the variance estimate 3.2e-3
}

TEST(Rng, CategoricalFrequenciesAndSupport) {
  Rng r(13);
  const std::vector<double> p = {0.1, 0.0, 0.6, 0.3};
  std::vector<int> counts(p.size(), 0);
  const int n = 100000;
  for (int i = 0; i < n; ++i) ++counts[r.Categorical(p)];
  EXPECT_EQ(counts[1], 0);  // never outside the support
  for (size_t i = 0; i < p.size(); ++i) {
    const double sd = std::sqrt(p[i] * (1 - p[i]) / n);
    EXPECT_NEAR(counts[i] / static_cast<double>(n), p[i], 5 * sd + 1e-12) << i;
  }
}

}  // namespace
}  // namespace tells
