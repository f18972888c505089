// How a running training job reports progress and learns that it should stop.
#pragma once

#include <functional>

namespace tells {

struct RunControl {
  // Called about every 1% of the step budget with the fraction done (0..1]. Returning
  // false cancels the job: training stops and returns absl::CancelledError.
  std::function<bool(double fraction)> progress;
};

}  // namespace tells
