#include "worker/train/joint.h"

#include <algorithm>

namespace tells {

bool BobBeatsOrTies(const JointOutcome& e) {
  return e.bob_success && (!e.alice_success || e.bob_length <= e.alice_length);
}
bool AliceBeatsBob(const JointOutcome& e) {
  return e.alice_success && (!e.bob_success || e.alice_length < e.bob_length);
}

double StepsPerReward(double steps, double reward) {
  return reward > steps / kMaxStepsPerReward ? steps / reward : kMaxStepsPerReward;
}

void JointStatsAccumulator::Add(const JointOutcome& e) {
  ++n_;
  bob_len_ += e.bob_length;
  bob_rew_ += e.bob_reward;
  alice_len_ += e.alice_length;
  alice_rew_ += e.alice_reward;
  beats_or_ties_ += BobBeatsOrTies(e) ? 1 : 0;
  alice_beats_ += AliceBeatsBob(e) ? 1 : 0;
  master_ += e.alice_master ? 1 : 0;
}

JointStats JointStatsAccumulator::Get() const {
  JointStats s;
  const double n = static_cast<double>(std::max<int64_t>(n_, 1));
  s.normalized_length = std::min(kMaxStepsPerReward,
                                 StepsPerReward(bob_len_, bob_rew_) / StepsPerReward(alice_len_, alice_rew_));
  s.bob_beats_or_ties = beats_or_ties_ / n;
  s.alice_beats_bob = alice_beats_ / n;
  s.bob_reward = bob_rew_ / n;
  s.bob_length = bob_len_ / n;
  s.alice_reward = alice_rew_ / n;
  s.alice_length = alice_len_ / n;
  s.master_key_rate = master_ / n;
  return s;
}

}  // namespace tells
