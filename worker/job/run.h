// Runs a parsed job with the trainer and gives its result (proto/tells/v1/result.proto):
// the same job gives the same message, digest included, on any machine and at any
// thread count. `tells-worker once` writes it as JSON (common/job/result.h's ResultJson).
#pragma once

#include "absl/status/statusor.h"
#include "common/job/job.h"
#include "common/job/result.h"
#include "worker/train/control.h"

namespace tells {

absl::StatusOr<v1::Result> RunJob(const JobSpec& job, const RunControl* control = nullptr);

}  // namespace tells
