#include "worker/train/observer.h"

#include <algorithm>
#include <cmath>

#include "worker/train/rng.h"

namespace tells {
namespace {

constexpr int A = kNumActions;
// Values this close to the best are ties: sums over goals of equal values need not agree
// in the last bits.
constexpr double kTieTolerance = 1e-9;
constexpr double kSure = 0.9;

// One of Alice's episodes and the observer's posterior after each of her steps.
struct AliceEpisode {
  int goal = 0;
  int length = 0;
  double reward = 0.0;
  bool success = false;
  bool master = false;
  std::vector<double> posterior;  // [k][g] after k of her steps, k = 0 .. length
};

void PlayAlice(const Game& game, std::span<const double> pi, int cap, Rng& rng, AliceEpisode* ep) {
  const int K = game.num_goals();
  const int S = game.num_states();
  const auto spawns = game.spawn_states(Role::kAlice);
  int s = spawns[rng.Below(static_cast<uint32_t>(spawns.size()))];
  GoalPosterior posterior(K);
  ep->posterior.assign(posterior.p().begin(), posterior.p().end());
  ep->length = 0;
  ep->reward = 0.0;
  ep->success = ep->master = false;
  while (ep->length < cap) {
    const int a = rng.Categorical(pi.subspan(static_cast<size_t>(ep->goal * S + s) * A, A));
    posterior.Observe(pi, S, s, a);
    ep->posterior.insert(ep->posterior.end(), posterior.p().begin(), posterior.p().end());
    const Transition& tr = game.Step(Role::kAlice, s, a);
    ep->reward += game.Reward(tr, ep->goal);
    if (tr.picked && game.holding(tr.next) == game.master_holding()) ep->master = true;
    s = tr.next;
    ++ep->length;
    if (tr.goal >= 0) {
      ep->success = tr.goal == ep->goal;
      break;
    }
  }
}

int BestAction(const double (&v)[A], Rng& ties) {
  const double best = *std::max_element(v, v + A);
  int tied[A];
  int n = 0;
  for (int a = 0; a < A; ++a) {
    if (v[a] >= best - kTieTolerance) tied[n++] = a;
  }
  return n == 1 ? tied[0] : tied[ties.Below(static_cast<uint32_t>(n))];
}

// A reference Bob beside one of her episodes; `weights(t)` is the distribution over goals
// he acts on at his step t.
template <class Weights>
JointOutcome PlayBob(const Game& game, const std::vector<double>& q, const AliceEpisode& alice, int spawn,
                     int cap, Rng& ties, Weights weights) {
  const int K = game.num_goals();
  const int S = game.num_states();
  JointOutcome out;
  out.alice_length = alice.length;
  out.alice_reward = alice.reward;
  out.alice_success = alice.success;
  out.alice_master = alice.master;
  int s = spawn;
  while (out.bob_length < cap) {
    const double* w = weights(out.bob_length);
    double v[A] = {};
    for (int g = 0; g < K; ++g) {
      if (w[g] == 0.0) continue;
      for (int a = 0; a < A; ++a) v[a] += w[g] * q[(static_cast<size_t>(g) * S + s) * A + a];
    }
    const Transition& tr = game.Step(Role::kBob, s, BestAction(v, ties));
    out.bob_reward += game.Reward(tr, alice.goal);
    s = tr.next;
    ++out.bob_length;
    if (tr.goal >= 0) {
      out.bob_success = tr.goal == alice.goal;
      break;
    }
  }
  return out;
}

// Sums over episodes of a per-step series that stays at its last value once she ends.
class SeriesMoments {
 public:
  explicit SeriesMoments(int length)
      : sum_(length, 0.0), sum_sq_(length, 0.0), from_(length + 1, 0.0), from_sq_(length + 1, 0.0) {}
  void Add(int t, double x) {
    sum_[t] += x;
    sum_sq_[t] += x * x;
  }
  // x at every step from t on.
  void AddFrom(int t, double x) {
    from_[t] += x;
    from_sq_[t] += x * x;
  }
  // Mean and standard error of the mean over n episodes, for t < length.
  void Get(int n, int length, std::vector<double>* mean, std::vector<double>* se) const {
    mean->resize(length);
    se->resize(length);
    double from = 0.0, from_sq = 0.0;
    for (int t = 0; t < length; ++t) {
      from += from_[t];
      from_sq += from_sq_[t];
      MeanAndError(sum_[t] + from, sum_sq_[t] + from_sq, n, &(*mean)[t], &(*se)[t]);
    }
  }
  static void MeanAndError(double sum, double sum_sq, int n, double* mean, double* se) {
    *mean = sum / n;
    const double var = n > 1 ? std::max(0.0, (sum_sq - n * *mean * *mean) / (n - 1)) : 0.0;
    *se = std::sqrt(var / n);
  }

 private:
  std::vector<double> sum_, sum_sq_, from_, from_sq_;
};

double EntropyBitsOf(const double* p, int n) {
  double h = 0.0;
  for (int g = 0; g < n; ++g) {
    if (p[g] > 0.0) h -= p[g] * std::log2(p[g]);
  }
  return h;
}

// What the observer reads over episodes: its posterior curves, and when it is sure.
class Readings {
 public:
  explicit Readings(int cap) : entropy_(cap + 1), p_true_(cap + 1) {}

  void Add(const AliceEpisode& ep, int num_goals) {
    longest_ = std::max(longest_, ep.length);
    int first_sure = -1;
    for (int t = 0; t <= ep.length; ++t) {
      const double* p = ep.posterior.data() + static_cast<size_t>(t) * num_goals;
      const double h = EntropyBitsOf(p, num_goals);
      if (t < ep.length) {
        entropy_.Add(t, h);
        p_true_.Add(t, p[ep.goal]);
      } else {
        entropy_.AddFrom(t, h);
        p_true_.AddFrom(t, p[ep.goal]);
      }
      if (first_sure < 0 && p[ep.goal] >= kSure) first_sure = t;
    }
    read_early_ += first_sure >= 0 && first_sure < ep.length ? 1.0 : 0.0;
    const double steps = first_sure >= 0 ? first_sure : ep.length;
    steps_sum_ += steps;
    steps_sq_ += steps * steps;
    never_ += first_sure < 0 ? 1.0 : 0.0;
  }

  // Over n episodes, into `out`, for K goals.
  void Get(int n, int num_goals, ObserverResult* out) const {
    std::vector<double> h_mean, h_se;
    entropy_.Get(n, longest_ + 1, &h_mean, &h_se);
    const double prior_bits = std::log2(static_cast<double>(num_goals));
    out->bits.resize(h_mean.size());
    for (size_t t = 0; t < h_mean.size(); ++t) out->bits[t] = prior_bits - h_mean[t];
    out->bits_se = h_se;
    p_true_.Get(n, longest_ + 1, &out->p_true, &out->p_true_se);
    SeriesMoments::MeanAndError(steps_sum_, steps_sq_, n, &out->steps_to_90, &out->steps_to_90_se);
    out->never_90 = never_ / n;
    out->read_before_end = read_early_ / n;
  }

 private:
  SeriesMoments entropy_, p_true_;
  double steps_sum_ = 0.0, steps_sq_ = 0.0, never_ = 0.0, read_early_ = 0.0;
  int longest_ = 0;
};

}  // namespace

GoalPosterior::GoalPosterior(int num_goals) : p_(num_goals, 1.0 / num_goals) {}

void GoalPosterior::Observe(std::span<const double> pi, int num_states, int s, int a) {
  double total = 0.0;
  for (size_t g = 0; g < p_.size(); ++g) {
    p_[g] *= pi[(g * num_states + s) * A + a];
    total += p_[g];
  }
  // total > 0 for any action she can take under some goal; normalising every step keeps
  // long prefixes from underflowing.
  for (double& x : p_) x /= total;
}

double GoalPosterior::EntropyBits() const { return EntropyBitsOf(p_.data(), static_cast<int>(p_.size())); }

std::vector<double> BobActionValues(const Game& game, double gamma) {
  const int K = game.num_goals();
  const int S = game.num_states();
  std::vector<double> q(static_cast<size_t>(K) * S * A, 0.0);
  std::vector<double> v(S, 0.0);
  for (int g = 0; g < K; ++g) {
    std::fill(v.begin(), v.end(), 0.0);
    double* qg = q.data() + static_cast<size_t>(g) * S * A;
    // Deterministic moves and gamma < 1: converges geometrically, exactly on shortest paths.
    for (int sweep = 0; sweep < 100000; ++sweep) {
      double change = 0.0;
      for (int s = 0; s < S; ++s) {
        if (game.is_terminal(s)) continue;
        double best = -1e300;
        for (int a = 0; a < A; ++a) {
          const Transition& tr = game.Step(Role::kBob, s, a);
          const double value = game.Reward(tr, g) + (tr.goal >= 0 ? 0.0 : gamma * v[tr.next]);
          qg[s * A + a] = value;
          best = std::max(best, value);
        }
        change = std::max(change, std::abs(best - v[s]));
        v[s] = best;
      }
      if (change < 1e-12) break;
    }
  }
  return q;
}

ObserverResult EvaluateObserver(const Game& game, std::span<const double> pi, const ObserverConfig& c) {
  const int K = game.num_goals();
  const int cap = c.max_episode_steps;
  const std::vector<double> q = BobActionValues(game, c.gamma);
  const auto bob_spawns = game.spawn_states(Role::kBob);
  Rng rng(c.seed, 1);
  Rng oracle_ties(c.seed, 2);
  Rng bayes_ties(c.seed, 2);
  Readings readings(cap);
  JointStatsAccumulator oracle, bayes;
  std::vector<double> one_hot(K);
  AliceEpisode ep;
  for (int i = 0; i < c.episodes; ++i) {
    ep.goal = static_cast<int>(rng.Below(K));
    const int bob_spawn = bob_spawns[rng.Below(static_cast<uint32_t>(bob_spawns.size()))];
    PlayAlice(game, pi, cap, rng, &ep);
    readings.Add(ep, K);
    std::fill(one_hot.begin(), one_hot.end(), 0.0);
    one_hot[ep.goal] = 1.0;
    oracle.Add(PlayBob(game, q, ep, bob_spawn, cap, oracle_ties, [&](int) { return one_hot.data(); }));
    bayes.Add(PlayBob(game, q, ep, bob_spawn, cap, bayes_ties, [&](int t) {
      return ep.posterior.data() + static_cast<size_t>(std::min(t + 1, ep.length)) * K;
    }));
  }
  ObserverResult out;
  readings.Get(std::max(c.episodes, 1), K, &out);
  out.oracle = oracle.Get();
  out.bayes = bayes.Get();
  return out;
}

}  // namespace tells
