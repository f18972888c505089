// Deterministic random numbers for training.
//
// Every sample is produced by our own code on top of xoshiro256++ (Blackman & Vigna),
// seeded through splitmix64, so a seed gives the same stream with any compiler or
// standard library. std::*_distribution is deliberately not used: its output is
// implementation-defined.
//
// Threading: an Rng is a plain value; use one per thread (or per job).
#pragma once

#include <cstdint>
#include <span>

namespace tells {

class Rng {
 public:
  // Streams from the same seed but different `stream` values are independent.
  explicit Rng(uint64_t seed, uint64_t stream = 0);

  uint64_t Next();
  // Uniform in [0, 1) with 53 random bits.
  double Uniform();
  // Uniform integer in [0, n). REQUIRES: n > 0.
  uint32_t Below(uint32_t n);
  // Standard normal (polar method; the second value of each pair is cached).
  double Normal();
  // Index i with probability p[i] / sum(p). REQUIRES: p non-empty, entries >= 0, sum > 0.
  int Categorical(std::span<const double> p);

 private:
  uint64_t s_[4];
  double cached_normal_ = 0.0;
  bool has_cached_ = false;
};

}  // namespace tells
