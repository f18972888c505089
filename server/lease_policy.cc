#include "server/lease_policy.h"

#include <algorithm>

namespace tells {

int FairShare(int max_jobs, const ShareInputs& in) {
  const int64_t slots = std::max<int64_t>(1, in.slots);
  const int64_t live_slots = std::max(in.live_slots, slots);
  const int64_t share = (in.left * slots + live_slots - 1) / live_slots - in.mine;
  return static_cast<int>(std::min<int64_t>(max_jobs, std::max<int64_t>(in.mine == 0 ? 1 : 0, share)));
}

size_t PickSweep(std::span<const SweepLoad> sweeps) {
  size_t best = kNoSweep;
  for (size_t i = 0; i < sweeps.size(); ++i) {
    const SweepLoad& s = sweeps[i];
    if (s.waiting <= 0) continue;
    if (best == kNoSweep || s.priority > sweeps[best].priority ||
        (s.priority == sweeps[best].priority && s.leased < sweeps[best].leased)) {
      best = i;
    }
  }
  return best;
}

}  // namespace tells
