#include "worker/train/bob.h"

#include <algorithm>
#include <cmath>

#include "worker/train/adam.h"
#include "worker/train/alice.h"
#include "worker/train/bob_net.h"
#include "worker/train/rng.h"

namespace tells {
namespace {

constexpr int A = kNumActions;

// One joint episode's trajectory (Bob's side) and outcome. Buffers are sized once.
struct JointEpisode : JointOutcome {
  explicit JointEpisode(int cap) : inputs(cap), bob_states(cap), bob_actions(cap), bob_rewards(cap) {}
  std::vector<int> inputs;  // Alice's (state, action) index seen by Bob at each step
  std::vector<int> bob_states;
  std::vector<int> bob_actions;
  std::vector<double> bob_rewards;
};

class JointPlayer {
 public:
  JointPlayer(const Game& game, std::span<const double> pi, const BobNet<float>& net, int cap)
      : game_(game), pi_(pi), net_(net), cap_(cap), work_(2 * net.hidden()) {}

  void Play(const float* params, Rng& rng, JointEpisode* ep) {
    const int S = game_.num_states();
    const int g = static_cast<int>(rng.Below(game_.num_goals()));
    const auto a_spawns = game_.spawn_states(Role::kAlice);
    const auto b_spawns = game_.spawn_states(Role::kBob);
    int sa = a_spawns[rng.Below(static_cast<uint32_t>(a_spawns.size()))];
    int sb = b_spawns[rng.Below(static_cast<uint32_t>(b_spawns.size()))];
    ep->bob_length = ep->alice_length = 0;
    ep->bob_reward = ep->alice_reward = 0.0;
    ep->bob_success = ep->alice_success = ep->alice_master = false;
    bool alice_done = false;
    bool bob_done = false;
    float h = 0.0f;
    float logp[A];
    float p[A];
    double pd[A];
    auto alice_step = [&]() {
      const int a = rng.Categorical(pi_.subspan(static_cast<size_t>(g * S + sa) * A, A));
      const int x = sa * A + a;
      const Transition& tr = game_.Step(Role::kAlice, sa, a);
      ep->alice_reward += game_.Reward(tr, g);
      if (tr.picked && game_.holding(tr.next) == game_.master_holding()) ep->alice_master = true;
      sa = tr.next;
      ++ep->alice_length;
      if (tr.goal >= 0 || ep->alice_length >= cap_) {
        alice_done = true;
        ep->alice_success = tr.goal == g;
      }
      return x;
    };
    while (!bob_done) {
      const int x = alice_done ? sa * A + kStay : alice_step();
      const int t = ep->bob_length;
      h = net_.GruStep(params, h, x, nullptr);
      net_.Head(params, h, sb, work_.data(), logp, p);
      for (int a = 0; a < A; ++a) pd[a] = p[a];
      const int a = rng.Categorical(pd);
      const Transition& tr = game_.Step(Role::kBob, sb, a);
      ep->inputs[t] = x;
      ep->bob_states[t] = sb;
      ep->bob_actions[t] = a;
      ep->bob_rewards[t] = game_.Reward(tr, g);
      ep->bob_reward += ep->bob_rewards[t];
      sb = tr.next;
      ++ep->bob_length;
      if (tr.goal >= 0 || ep->bob_length >= cap_) {
        bob_done = true;
        ep->bob_success = tr.goal == g;
      }
    }
    while (!alice_done) alice_step();  // her outcome decides who won
  }

 private:
  const Game& game_;
  std::span<const double> pi_;
  const BobNet<float>& net_;
  int cap_;
  std::vector<float> work_;
};

// The training's per-episode series, from which the curves are made.
struct Series {
  std::vector<double> step, bob_len, bob_rew, alice_len, alice_rew, bot, abb;
  void Add(int64_t k, const JointEpisode& ep) {
    step.push_back(static_cast<double>(k));
    bob_len.push_back(ep.bob_length);
    bob_rew.push_back(ep.bob_reward);
    alice_len.push_back(ep.alice_length);
    alice_rew.push_back(ep.alice_reward);
    bot.push_back(BobBeatsOrTies(ep) ? 1.0 : 0.0);
    abb.push_back(AliceBeatsBob(ep) ? 1.0 : 0.0);
  }
  // Running means with the paper's windows, sampled at bin ends.
  Curves Thinned(const BobConfig& c) const {
    const auto bob_spr = RunningRatio(bob_len, bob_rew, c.length_window, kMaxStepsPerReward);
    const auto alice_spr = RunningRatio(alice_len, alice_rew, c.length_window, kMaxStepsPerReward);
    std::vector<double> norm(bob_spr.size());
    for (size_t i = 0; i < norm.size(); ++i)
      norm[i] = std::min(kMaxStepsPerReward, bob_spr[i] / alice_spr[i]);
    Curves out;
    out.emplace_back("step", BinLast(step));
    out.emplace_back("normalized_length", BinLast(norm));
    out.emplace_back("bob_length", BinLast(RunningMean(bob_len, c.length_window)));
    out.emplace_back("alice_length", BinLast(RunningMean(alice_len, c.length_window)));
    out.emplace_back("bob_reward", BinLast(RunningMean(bob_rew, c.length_window)));
    out.emplace_back("bob_beats_or_ties", BinLast(RunningMean(bot, c.win_window)));
    out.emplace_back("alice_beats_bob", BinLast(RunningMean(abb, c.win_window)));
    return out;
  }
};

}  // namespace

absl::StatusOr<BobResult> TrainBob(const Game& game, std::span<const double> alice_pi, const BobConfig& c,
                                   const RunControl* control) {
  const int cap = c.max_episode_steps;
  const BobNet<float> net(game.num_states() * A, game.num_states(), c.hidden);
  const int n = net.num_params();
  std::vector<float> params(n);
  std::vector<float> grad(n, 0.0f);
  {
    Rng init_rng(c.seed, 1);
    net.Init(init_rng, params.data());
  }
  Rng rng(c.seed, 2);
  Adam adam(n, AdamConfig{c.lr, c.adam_beta1, c.adam_beta2, c.adam_eps});
  JointPlayer player(game, alice_pi, net, cap);
  JointEpisode ep(cap);
  std::vector<GruCache> prefix(cap);
  std::vector<float> work(2 * c.hidden);
  std::vector<double> ret(cap);
  float logp[A];
  float p[A];
  Series series;
  int64_t k = 0;
  double next_report = 0.01;
  while (true) {
    const double eta = AnnealedEntropy(c.entropy_start, c.entropy_end, k, c.steps);
    player.Play(params.data(), rng, &ep);
    const int T = ep.bob_length;
    double acc = 0.0;
    for (int t = T - 1; t >= 0; --t) {
      acc = ep.bob_rewards[t] + c.gamma * acc;
      ret[t] = acc;
    }
    // One Adam step per transition, each recomputing the GRU prefix with the parameters
    // as already updated.
    for (int t = 0; t < T; ++t) {
      float h = 0.0f;
      for (int i = 0; i <= t; ++i) h = net.GruStep(params.data(), h, ep.inputs[i], &prefix[i]);
      const int sb = ep.bob_states[t];
      const float v = net.Head(params.data(), h, sb, work.data(), logp, p);
      net.Backward(params.data(), std::span<const GruCache>(prefix.data(), t + 1), h, sb, work.data(), logp,
                   p, ep.bob_actions[t], ret[t] - v, ret[t], v, eta, c.value_weight, grad.data());
      adam.StepAndClear(params.data(), grad.data());
    }
    k += T;
    series.Add(k, ep);
    const double fraction = std::min(1.0, static_cast<double>(k) / static_cast<double>(c.steps));
    if (control != nullptr && control->progress && (fraction >= next_report || k >= c.steps)) {
      next_report = fraction + 0.01;
      if (!control->progress(fraction)) return absl::CancelledError("bob training cancelled");
    }
    if (k >= c.steps) break;
  }
  BobResult out;
  out.steps_taken = k;
  out.episodes = static_cast<int64_t>(series.step.size());
  Rng eval_rng(c.seed, 3);
  JointStatsAccumulator stats;
  for (int i = 0; i < c.eval_episodes; ++i) {
    player.Play(params.data(), eval_rng, &ep);
    stats.Add(ep);
  }
  out.eval = stats.Get();
  out.curves = series.Thinned(c);
  out.params = std::move(params);
  return out;
}

}  // namespace tells
