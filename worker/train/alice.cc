#include "worker/train/alice.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "common/game/det_math.h"
#include "worker/train/adam.h"
#include "worker/train/alice_loss.h"
#include "worker/train/info_estimate.h"
#include "worker/train/rng.h"

namespace tells {

const char* RegularizerName(Regularizer r) {
  switch (r) {
    case Regularizer::kNone:
      return "none";
    case Regularizer::kAction:
      return "action";
    case Regularizer::kState:
      return "state";
  }
  return "?";
}

double AnnealedEntropy(double start, double end, int64_t k, int64_t budget) {
  if (budget <= 1 || k >= budget - 1) return end;
  const double frac = static_cast<double>(k) / static_cast<double>(budget - 1);
  return start * dmath::Pow(end / start, frac);
}

namespace {

struct EpisodeRecord {
  int goal;
  int64_t start_k;
  int length;
  double reward;
  double kl_sum;     // sum over t of KL[pi_g || pi_0](s_t), bits
  double ratio_sum;  // sum over s_0..s_T of log2 p_emp(s|g)/p_emp(s)
  bool master;
  bool own_key;
};

}  // namespace

absl::StatusOr<AliceResult> TrainAlice(const Game& game, const AliceConfig& c, const RunControl* control) {
  constexpr int A = kNumActions;
  const int G = game.num_goals();
  const int S = game.num_states();
  const int n_logits = G * S * A;
  const int n_params = n_logits + G * S;
  const int cap = c.max_episode_steps;
  const bool is_action = c.regularizer == Regularizer::kAction;
  const bool is_state = c.regularizer == Regularizer::kState;
  const double inv_ln2 = 1.0 / std::numbers::ln2;

  std::vector<float> params(n_params);
  std::vector<float> grad(n_params, 0.0f);
  {
    Rng init_rng(c.seed, 1);
    for (float& p : params) p = static_cast<float>(c.init_std * init_rng.Normal());
  }
  Rng rng(c.seed, 2);
  Adam adam(n_params, AdamConfig{c.lr, c.adam_beta1, c.adam_beta2, c.adam_eps});
  const std::vector<double> rho(G, 1.0 / G);
  StateCounts counts(G, S);
  const auto spawns = game.spawn_states(Role::kAlice);

  // Episode buffers, sized once.
  std::vector<int> states(cap + 1);
  std::vector<int> actions(cap);
  std::vector<double> rewards(cap);
  std::vector<double> kl(cap);
  std::vector<double> log_iw(static_cast<size_t>(cap) * G);  // log pi_h(a_t|s_t) / pi_g(a_t|s_t)
  std::vector<double> ret(cap);
  std::vector<double> cf_ret(static_cast<size_t>(cap) * G);
  std::vector<double> cf_reward(static_cast<size_t>(cap) * G);
  // The base policy's goal weights at each step's state: rho, or p_emp(g|s_t) (posterior).
  const bool posterior = c.base_policy == BasePolicy::kPosterior;
  std::vector<double> base_w(static_cast<size_t>(cap) * G);
  std::vector<EpisodeRecord> episodes;
  episodes.reserve(static_cast<size_t>(std::min<int64_t>(c.steps / 4 + 16, 1 << 20)));

  double local[kMaxGoals * A];
  double p[kMaxGoals][A];
  double logp[kMaxGoals][A];
  double dlocal[kMaxGoals * A];
  double cf_coef[kMaxGoals];
  int64_t clipped = 0;
  int64_t cf_weights = 0;

  auto load_local = [&](int s) {
    for (int h = 0; h < G; ++h) {
      const float* row = &params[(h * S + s) * A];
      for (int a = 0; a < A; ++a) local[h * A + a] = row[a];
    }
  };

  int64_t k = 0;
  double next_report = 0.01;
  while (true) {
    const int64_t start_k = k;
    const double eta = AnnealedEntropy(c.entropy_start, c.entropy_end, k, c.steps);
    const int g = static_cast<int>(rng.Below(G));
    int s = spawns[rng.Below(static_cast<uint32_t>(spawns.size()))];

    // Roll out with the parameters fixed.
    int T = 0;
    double episode_reward = 0.0;
    double kl_sum = 0.0;
    while (T < cap) {
      load_local(s);
      for (int h = 0; h < G; ++h) Softmax(&local[h * A], A, p[h], logp[h]);
      const int a = rng.Categorical(p[g]);
      const double* w = rho.data();
      if (posterior) {
        double* wt = &base_w[static_cast<size_t>(T) * G];
        double sum = 0.0;
        for (int h = 0; h < G; ++h) sum += wt[h] = counts.Posterior(rho[h], h, s);
        for (int h = 0; h < G; ++h) wt[h] /= sum;
        w = wt;
      }
      double q[A] = {0, 0, 0, 0, 0};
      for (int h = 0; h < G; ++h) {
        for (int b = 0; b < A; ++b) q[b] += w[h] * p[h][b];
      }
      double logq[A];
      for (int b = 0; b < A; ++b) logq[b] = dmath::Log(q[b]);
      kl[T] = 0.0;
      for (int b = 0; b < A; ++b) kl[T] += p[g][b] * (logp[g][b] - logq[b]);
      kl[T] *= inv_ln2;
      kl_sum += kl[T];
      if (is_state) {
        for (int h = 0; h < G; ++h) log_iw[T * G + h] = logp[h][a] - logp[g][a];
      }
      const Transition& tr = game.Step(Role::kAlice, s, a);
      states[T] = s;
      actions[T] = a;
      rewards[T] = game.Reward(tr, g);
      episode_reward += rewards[T];
      s = tr.next;
      ++T;
      if (tr.goal >= 0) break;
    }
    states[T] = s;
    k += T;

    // Algorithm 2 updates the counts once per episode, before its updates. They are
    // kept for every regulariser: they give the state-information estimate.
    for (int t = 0; t <= T; ++t) counts.Add(g, states[t]);
    double ratio_sum = 0.0;
    for (int t = 0; t <= T; ++t) ratio_sum += dmath::Log(counts.Ratio(g, states[t])) * inv_ln2;

    // Modified rewards and returns.
    double acc = 0.0;
    for (int t = T - 1; t >= 0; --t) {
      double r = rewards[t];
      if (c.info_in_return && is_action) r += c.beta * kl[t];
      if (c.info_in_return && is_state) {
        const int st = states[t];
        r += c.beta * inv_ln2 * (1.0 - counts.Posterior(rho[g], g, st) + dmath::Log(counts.Ratio(g, st)));
      }
      acc = r + c.gamma * acc;
      ret[t] = acc;
    }
    if (is_state) {
      // Counterfactual goal rewards with the clipped importance-weight product 0..t.
      for (int h = 0; h < G; ++h) {
        if (h == g) continue;
        double log_w = 0.0;
        for (int t = 0; t < T; ++t) {
          log_w += log_iw[t * G + h];
          double w = dmath::Exp(log_w);
          ++cf_weights;
          if (w > c.iw_clip) {
            w = c.iw_clip;
            ++clipped;
          }
          cf_reward[t * G + h] = w * counts.Ratio(g, states[t]);
        }
        double cf_acc = 0.0;
        for (int t = T - 1; t >= 0; --t) {
          cf_acc = cf_reward[t * G + h] + c.gamma * cf_acc;
          cf_ret[t * G + h] = cf_acc;
        }
      }
    }

    // One Adam step per transition, in order, each on the already-updated parameters.
    TransitionTerms terms;
    terms.num_goals = G;
    terms.rho = rho.data();
    terms.goal = g;
    terms.eta = eta;
    terms.value_weight = c.value_weight;
    terms.beta_kl = is_action ? c.beta : 0.0;
    terms.cf_coef = is_state ? cf_coef : nullptr;
    for (int t = 0; t < T; ++t) {
      const int st = states[t];
      load_local(st);
      float& v_param = params[n_logits + g * S + st];
      const double v = v_param;
      if (posterior) terms.rho = &base_w[static_cast<size_t>(t) * G];
      terms.action = actions[t];
      terms.target = ret[t];
      terms.advantage = ret[t] - v;
      if (is_state) {
        for (int h = 0; h < G; ++h) {
          cf_coef[h] = h == g ? 0.0 : c.beta * inv_ln2 * rho[h] * cf_ret[t * G + h];
        }
      }
      double dv = 0.0;
      AliceTransitionLoss(std::span<const double>(local, G * A), v, terms, dlocal, &dv);
      for (int h = 0; h < G; ++h) {
        float* grow = &grad[(h * S + st) * A];
        for (int a = 0; a < A; ++a) grow[a] = static_cast<float>(dlocal[h * A + a]);
      }
      grad[n_logits + g * S + st] = static_cast<float>(dv);
      adam.StepAndClear(params.data(), grad.data());
    }

    const int holding = game.holding(states[T]);
    episodes.push_back(EpisodeRecord{g, start_k, T, episode_reward, kl_sum, ratio_sum,
                                     holding == game.master_holding() && holding >= 0,
                                     game.has_keys() && holding == game.key_holding(g)});

    const double fraction = std::min(1.0, static_cast<double>(k) / static_cast<double>(c.steps));
    if (control != nullptr && control->progress && (fraction >= next_report || k >= c.steps)) {
      next_report = fraction + 0.01;
      if (!control->progress(fraction)) return absl::CancelledError("alice training cancelled");
    }
    if (k >= c.steps) break;
  }

  AliceResult out;
  out.num_goals = G;
  out.num_states = S;
  out.logits.assign(params.begin(), params.begin() + n_logits);
  out.values.assign(params.begin() + n_logits, params.end());
  out.policy.resize(n_logits);
  for (int i = 0; i < G * S; ++i) {
    double lg[A];
    double lp[A];
    for (int a = 0; a < A; ++a) lg[a] = params[i * A + a];
    Softmax(lg, A, &out.policy[i * A], lp);
  }
  out.steps_taken = k;
  out.episodes = static_cast<int64_t>(episodes.size());
  out.clip_rate = cf_weights > 0 ? static_cast<double>(clipped) / static_cast<double>(cf_weights) : 0.0;

  // Tail statistics: episodes starting in the last 10% of the budget (at least the last).
  const int64_t tail_start = c.steps - c.steps / 10;
  size_t first = episodes.size() - 1;
  while (first > 0 && episodes[first - 1].start_k >= tail_start) --first;
  InfoEstimate estimate(G);
  double reward_sum = 0.0;
  double length_sum = 0.0;
  double master_sum = 0.0;
  double own_sum = 0.0;
  for (size_t i = first; i < episodes.size(); ++i) {
    const auto& e = episodes[i];
    reward_sum += e.reward;
    length_sum += e.length;
    master_sum += e.master ? 1.0 : 0.0;
    own_sum += e.own_key ? 1.0 : 0.0;
    estimate.Add(e.goal, e.kl_sum, e.length, e.ratio_sum, e.length + 1);
  }
  const double n_tail = static_cast<double>(episodes.size() - first);
  out.mean_reward = reward_sum / n_tail;
  out.mean_length = length_sum / n_tail;
  out.master_key_rate = master_sum / n_tail;
  out.own_key_rate = own_sum / n_tail;
  out.i_action_bits_est = estimate.ActionBits(rho);
  out.i_state_bits_est = estimate.StateBits(rho);

  // Curves, thinned by bin means over episodes.
  std::vector<double> step(episodes.size()), reward(episodes.size()), length(episodes.size()),
      info_a(episodes.size()), info_s(episodes.size()), master(episodes.size()), own(episodes.size());
  for (size_t i = 0; i < episodes.size(); ++i) {
    const auto& e = episodes[i];
    step[i] = static_cast<double>(e.start_k + e.length);
    reward[i] = e.reward;
    length[i] = e.length;
    info_a[i] = e.kl_sum / e.length;
    info_s[i] = e.ratio_sum / (e.length + 1);
    master[i] = e.master ? 1.0 : 0.0;
    own[i] = e.own_key ? 1.0 : 0.0;
  }
  out.curves.emplace_back("step", BinLast(step));
  out.curves.emplace_back("reward", BinMeans(reward));
  out.curves.emplace_back("length", BinMeans(length));
  out.curves.emplace_back("info_action_bits", BinMeans(info_a));
  out.curves.emplace_back("info_state_bits", BinMeans(info_s));
  if (game.master_holding() >= 0) out.curves.emplace_back("master_key", BinMeans(master));
  if (game.has_keys()) out.curves.emplace_back("own_key", BinMeans(own));
  return out;
}

}  // namespace tells
