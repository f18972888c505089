// A parsed job (common/job/job.h) as the trainer's configs.
#pragma once

#include "common/job/job.h"
#include "worker/train/alice.h"
#include "worker/train/bob.h"
#include "worker/train/observer.h"

namespace tells {

// REQUIRES: job.role is Role::kAlice (AliceConfigOf), Role::kBob (BobConfigOf) or
// Role::kObserver (ObserverConfigOf).
AliceConfig AliceConfigOf(const JobSpec& job);
BobConfig BobConfigOf(const JobSpec& job);
ObserverConfig ObserverConfigOf(const JobSpec& job);

// The schema's defaults for nav5x5 (for tests and benchmarks that set a few fields).
AliceConfig DefaultAliceConfig();
BobConfig DefaultBobConfig();

}  // namespace tells
