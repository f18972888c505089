// Learning curves: named series, thinned to a bounded number of points.
#pragma once

#include <string>
#include <utility>
#include <vector>

namespace tells {

// Ordered (name, values) pairs; every series of one job has the same length.
using Curves = std::vector<std::pair<std::string, std::vector<double>>>;

// Up to 2,000 points per series would do; 200 still resolve the paper's figures
// several times over (Bob's curves are running means over 500- and 1,000-episode windows,
// Alice's bin means) and keep a short Alice's result document ~15 kB, which matters when
// jobs take milliseconds (500 until training version 3).
inline constexpr int kMaxCurvePoints = 200;

// Means of consecutive bins: min(n, max_points) bins, bin i = [i*n/m, (i+1)*n/m).
std::vector<double> BinMeans(const std::vector<double>& x, int max_points = kMaxCurvePoints);
// The last value of each bin (for a cumulative axis such as training steps).
std::vector<double> BinLast(const std::vector<double>& x, int max_points = kMaxCurvePoints);
// Trailing running mean over `window` values (fewer at the start).
std::vector<double> RunningMean(const std::vector<double>& x, int window);
// Trailing running ratio sum(num)/sum(den) over `window` values; `cap` where sum(den) <= 0.
std::vector<double> RunningRatio(const std::vector<double>& num, const std::vector<double>& den, int window,
                                 double cap);

}  // namespace tells
