// The scheduler's lease policy as pure functions: how many jobs a worker is leased, and
// from which sweep each one comes. scheduler_leases.cc applies them under its lock.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

namespace tells {

// What a worker's share of the work left depends on.
struct ShareInputs {
  int64_t left = 0;        // jobs waiting, and jobs leased to live workers
  int64_t live_slots = 0;  // slots of the workers seen within a lease period
  int64_t slots = 0;       // the asking worker's
  int64_t mine = 0;        // jobs leased to the asking worker
};

// At most `max_jobs`; near the end of the work no more than the worker's share by slots
// of what is left (so that none sits idle while another still has a queue of the last
// jobs), less what it holds; and one when it holds none, so that nobody starves.
int FairShare(int max_jobs, const ShareInputs& in);

// A sweep with jobs waiting, as the lease policy sees it.
struct SweepLoad {
  int32_t priority = 0;
  int64_t leased = 0;   // its jobs leased now, this lease's included
  int64_t waiting = 0;  // its jobs pending and not yet taken by this lease
};

// The sweep to take the next job from, of `sweeps` in id order: the highest priority,
// then the fewest jobs leased (equal priorities share the workers), then the oldest.
// kNoSweep when none has a job waiting.
inline constexpr size_t kNoSweep = static_cast<size_t>(-1);
size_t PickSweep(std::span<const SweepLoad> sweeps);

}  // namespace tells
