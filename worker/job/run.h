// Runs a parsed job with the trainer and writes its result document:
//   {"job": ..., "key": ..., "metrics": {...}, "curves": {...}, "policy": {...}, "digest": ...}
// with a fixed key order and number formatting, so that equal results are equal bytes
// (common/job/result.h's canonical form). `policy` is an Alice's only.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "common/job/job.h"
#include "worker/train/control.h"

namespace tells {

absl::StatusOr<std::string> RunJob(const JobSpec& job, const RunControl* control = nullptr);

}  // namespace tells
