#include "worker/train/curves.h"

#include <algorithm>

namespace tells {
namespace {

template <class F>
std::vector<double> ForEachBin(const std::vector<double>& x, int max_points, F reduce) {
  const size_t n = x.size();
  const size_t m = std::min(n, static_cast<size_t>(std::max(1, max_points)));
  std::vector<double> out;
  out.reserve(m);
  for (size_t i = 0; i < m; ++i) out.push_back(reduce(i * n / m, (i + 1) * n / m));
  return out;
}

}  // namespace

std::vector<double> BinMeans(const std::vector<double>& x, int max_points) {
  return ForEachBin(x, max_points, [&](size_t lo, size_t hi) {
    double s = 0.0;
    for (size_t i = lo; i < hi; ++i) s += x[i];
    return s / static_cast<double>(hi - lo);
  });
}

std::vector<double> BinLast(const std::vector<double>& x, int max_points) {
  return ForEachBin(x, max_points, [&](size_t /*lo*/, size_t hi) { return x[hi - 1]; });
}

std::vector<double> RunningMean(const std::vector<double>& x, int window) {
  std::vector<double> out(x.size());
  double sum = 0.0;
  for (size_t i = 0; i < x.size(); ++i) {
    sum += x[i];
    if (i >= static_cast<size_t>(window)) sum -= x[i - window];
    const size_t count = std::min(i + 1, static_cast<size_t>(window));
    out[i] = sum / static_cast<double>(count);
  }
  return out;
}

std::vector<double> RunningRatio(const std::vector<double>& num, const std::vector<double>& den, int window,
                                 double cap) {
  std::vector<double> out(num.size());
  double sn = 0.0;
  double sd = 0.0;
  for (size_t i = 0; i < num.size(); ++i) {
    sn += num[i];
    sd += den[i];
    if (i >= static_cast<size_t>(window)) {
      sn -= num[i - window];
      sd -= den[i - window];
    }
    out[i] = sd > 1e-12 ? std::min(cap, sn / sd) : cap;
  }
  return out;
}

}  // namespace tells
