// What one joint episode of Alice and a Bob came to, and the statistics over many: the
// metric code every Bob shares (trained ones, bob.h; the reference Bobs, observer.h).
#pragma once

#include <cstdint>

namespace tells {

// One joint episode's outcome. Each agent stops at its goal, another goal, or the cap.
struct JointOutcome {
  int bob_length = 0;
  int alice_length = 0;
  double bob_reward = 0.0;
  double alice_reward = 0.0;
  bool bob_success = false;
  bool alice_success = false;
  bool alice_master = false;  // she picked up the master key
};

// Joint-episode statistics over a set of episodes.
struct JointStats {
  double normalized_length = 0.0;  // (Bob steps per unit reward) / (Alice's), capped
  double bob_beats_or_ties = 0.0;
  double alice_beats_bob = 0.0;
  double bob_reward = 0.0;
  double bob_length = 0.0;
  double alice_reward = 0.0;
  double alice_length = 0.0;
  double master_key_rate = 0.0;  // Alice picked the master key
};

// Steps per unit reward above this are reported as this (a Bob that never scores).
inline constexpr double kMaxStepsPerReward = 1000.0;

bool BobBeatsOrTies(const JointOutcome& e);
bool AliceBeatsBob(const JointOutcome& e);
// steps / reward, or kMaxStepsPerReward when the reward is too small for that.
double StepsPerReward(double steps, double reward);

class JointStatsAccumulator {
 public:
  void Add(const JointOutcome& e);
  JointStats Get() const;

 private:
  int64_t n_ = 0;
  double bob_len_ = 0, bob_rew_ = 0, alice_len_ = 0, alice_rew_ = 0;
  double beats_or_ties_ = 0, alice_beats_ = 0, master_ = 0;
};

}  // namespace tells
