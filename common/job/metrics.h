// The metrics a job reports, each with the range its value must lie in: what the
// coordinator checks every result's metrics against before recording them (a value out
// of range is a damaged or made-up result). docs/model.md says what each one means.
#pragma once

#include <span>
#include <string_view>

#include "absl/status/status.h"

namespace tells {

struct MetricSpec {
  std::string_view name;
  double min;
  double max;
};

// Every metric any job reports.
std::span<const MetricSpec> MetricSpecs();

// OK if `name` is a known metric and `value` is finite and within its range; otherwise
// InvalidArgument naming the metric, its value and the range.
absl::Status CheckMetric(std::string_view name, double value);

}  // namespace tells
