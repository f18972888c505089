// The lease policy (server/lease_policy.h) alone: shares near the end of the work, and
// which sweep a job comes from.
#include "server/lease_policy.h"

#include <gtest/gtest.h>

#include <vector>

namespace tells {
namespace {

TEST(FairShare, PlentyOfWorkGivesWhatIsAskedFor) {
  EXPECT_EQ(FairShare(8, {.left = 1000, .live_slots = 4, .slots = 2, .mine = 0}), 8);
}

TEST(FairShare, TheLastJobsAreSharedBySlots) {
  // 10 jobs left over 4 live slots: a 2-slot worker's share is ceil(10 * 2 / 4) = 5, less
  // the 3 it holds.
  EXPECT_EQ(FairShare(8, {.left = 10, .live_slots = 4, .slots = 2, .mine = 3}), 2);
  EXPECT_EQ(FairShare(8, {.left = 10, .live_slots = 4, .slots = 2, .mine = 5}), 0);
  EXPECT_EQ(FairShare(8, {.left = 10, .live_slots = 4, .slots = 2, .mine = 9}), 0);
}

TEST(FairShare, AWorkerHoldingNothingGetsOneEvenPastItsShare) {
  EXPECT_EQ(FairShare(8, {.left = 1, .live_slots = 100, .slots = 1, .mine = 0}), 1);
  EXPECT_EQ(FairShare(0, {.left = 1, .live_slots = 100, .slots = 1, .mine = 0}), 0);  // it asked for none
}

TEST(FairShare, AWorkerNotYetCountedAsLiveCountsItsOwnSlots) {
  // live_slots below its own slots (it was not seen within a lease period yet).
  EXPECT_EQ(FairShare(8, {.left = 6, .live_slots = 0, .slots = 3, .mine = 0}), 6);
  EXPECT_EQ(FairShare(8, {.left = 6, .live_slots = 0, .slots = 0, .mine = 0}), 6);  // slots at least 1
}

TEST(PickSweep, HighestPriorityThenFewestLeasedThenOldest) {
  std::vector<SweepLoad> s = {{0, 5, 10}, {0, 2, 10}, {1, 9, 3}, {0, 2, 10}};
  EXPECT_EQ(PickSweep(s), 2u);  // priority first
  s[2].waiting = 0;
  EXPECT_EQ(PickSweep(s), 1u);  // then the fewest leased, the oldest of equals
  s[1].leased = 3;
  EXPECT_EQ(PickSweep(s), 3u);
  for (auto& l : s) l.waiting = 0;
  EXPECT_EQ(PickSweep(s), kNoSweep);
  EXPECT_EQ(PickSweep({}), kNoSweep);
}

TEST(PickSweep, EqualPrioritiesShareJobByJob) {
  std::vector<SweepLoad> s = {{0, 0, 4}, {0, 0, 4}};
  std::vector<size_t> order;
  for (int i = 0; i < 6; ++i) {
    const size_t k = PickSweep(s);
    order.push_back(k);
    s[k].leased++;
    s[k].waiting--;
  }
  EXPECT_EQ(order, (std::vector<size_t>{0, 1, 0, 1, 0, 1}));
}

}  // namespace
}  // namespace tells
