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

constexpr int A = kNumActions;
constexpr double kInvLn2 = 1.0 / std::numbers::ln2;

// One training in stages: an episode rolled out with the parameters fixed, its returns
// (and the state regulariser's counterfactual returns), then one Adam step per
// transition; at the end, the frozen policy, the tail's statistics and the curves.
class AliceTrainer {
 public:
  AliceTrainer(const Game& game, const AliceConfig& c);
  // Rolls an episode out from a goal and a spawn drawn now; returns its length T (the
  // states are states_[0..T], the actions actions_[0..T-1]).
  int Rollout(int g);
  // Updates the state counts with the episode (Algorithm 2 does it once per episode,
  // before its updates; they are kept for every regulariser: they give the state
  // information estimate) and returns its sum of log2 p_emp(s|g)/p_emp(s).
  double CountStates(int g, int T);
  void Returns(int g, int T);
  void CounterfactualReturns(int g, int T);
  void Update(int g, int T, double eta);
  void Record(int g, int64_t start_k, int T, double ratio_sum);
  AliceResult Finish(int64_t steps_taken) const;

  Rng rng;  // the episodes' goals, spawns and actions

 private:
  void LoadLocal(int s);
  void Tail(AliceResult* out) const;
  void AddCurves(AliceResult* out) const;

  const Game& game_;
  const AliceConfig& c_;
  const int G, S, n_logits_, cap_;
  const bool is_action_, is_state_, posterior_;
  std::vector<float> params_, grad_;
  Adam adam_;
  const std::vector<double> rho_;
  StateCounts counts_;
  // Episode buffers, sized once.
  std::vector<int> states_, actions_;
  std::vector<double> rewards_, kl_, log_iw_, ret_, cf_ret_,
      cf_reward_;  // log_iw: log pi_h(a_t|s_t)/pi_g(a_t|s_t)
  // The base policy's goal weights at each step's state: rho, or p_emp(g|s_t) (posterior).
  std::vector<double> base_w_;
  std::vector<EpisodeRecord> episodes_;
  double episode_reward_ = 0.0;
  double kl_sum_ = 0.0;
  double local_[kMaxGoals * A];
  double p_[kMaxGoals][A];
  double logp_[kMaxGoals][A];
  double dlocal_[kMaxGoals * A];
  double cf_coef_[kMaxGoals];
  int64_t clipped_ = 0;
  int64_t cf_weights_ = 0;
};

std::vector<float> InitialParams(const AliceConfig& c, size_t n) {
  std::vector<float> params(n);
  Rng init_rng(c.seed, 1);
  for (float& p : params) p = static_cast<float>(c.init_std * init_rng.Normal());
  return params;
}

AliceTrainer::AliceTrainer(const Game& game, const AliceConfig& c)
    : rng(c.seed, 2),
      game_(game),
      c_(c),
      G(game.num_goals()),
      S(game.num_states()),
      n_logits_(G * S * A),
      cap_(c.max_episode_steps),
      is_action_(c.regularizer == Regularizer::kAction),
      is_state_(c.regularizer == Regularizer::kState),
      posterior_(c.base_policy == BasePolicy::kPosterior),
      params_(InitialParams(c, static_cast<size_t>(n_logits_) + static_cast<size_t>(G) * S)),
      grad_(params_.size(), 0.0f),
      adam_(static_cast<int>(params_.size()), AdamConfig{c.lr, c.adam_beta1, c.adam_beta2, c.adam_eps}),
      rho_(G, 1.0 / G),
      counts_(G, S),
      states_(cap_ + 1),
      actions_(cap_),
      rewards_(cap_),
      kl_(cap_),
      log_iw_(static_cast<size_t>(cap_) * G),
      ret_(cap_),
      cf_ret_(static_cast<size_t>(cap_) * G),
      cf_reward_(static_cast<size_t>(cap_) * G),
      base_w_(static_cast<size_t>(cap_) * G) {
  episodes_.reserve(static_cast<size_t>(std::min<int64_t>(c.steps / 4 + 16, 1 << 20)));
}

void AliceTrainer::LoadLocal(int s) {
  for (int h = 0; h < G; ++h) {
    const float* row = &params_[(h * S + s) * A];
    for (int a = 0; a < A; ++a) local_[h * A + a] = row[a];
  }
}

int AliceTrainer::Rollout(int g) {
  const auto spawns = game_.spawn_states(Role::kAlice);
  int s = spawns[rng.Below(static_cast<uint32_t>(spawns.size()))];
  int T = 0;
  episode_reward_ = 0.0;
  kl_sum_ = 0.0;
  while (T < cap_) {
    LoadLocal(s);
    for (int h = 0; h < G; ++h) Softmax(&local_[h * A], A, p_[h], logp_[h]);
    const int a = rng.Categorical(p_[g]);
    const double* w = rho_.data();
    if (posterior_) {
      double* wt = &base_w_[static_cast<size_t>(T) * G];
      double sum = 0.0;
      for (int h = 0; h < G; ++h) sum += wt[h] = counts_.Posterior(rho_[h], h, s);
      for (int h = 0; h < G; ++h) wt[h] /= sum;
      w = wt;
    }
    double q[A] = {0, 0, 0, 0, 0};
    for (int h = 0; h < G; ++h) {
      for (int b = 0; b < A; ++b) q[b] += w[h] * p_[h][b];
    }
    double logq[A];
    for (int b = 0; b < A; ++b) logq[b] = dmath::Log(q[b]);
    kl_[T] = 0.0;
    for (int b = 0; b < A; ++b) kl_[T] += p_[g][b] * (logp_[g][b] - logq[b]);
    kl_[T] *= kInvLn2;
    kl_sum_ += kl_[T];
    if (is_state_) {
      for (int h = 0; h < G; ++h) log_iw_[T * G + h] = logp_[h][a] - logp_[g][a];
    }
    const Transition& tr = game_.Step(Role::kAlice, s, a);
    states_[T] = s;
    actions_[T] = a;
    rewards_[T] = game_.Reward(tr, g);
    episode_reward_ += rewards_[T];
    s = tr.next;
    ++T;
    if (tr.goal >= 0) break;
  }
  states_[T] = s;
  return T;
}

double AliceTrainer::CountStates(int g, int T) {
  for (int t = 0; t <= T; ++t) counts_.Add(g, states_[t]);
  double ratio_sum = 0.0;
  for (int t = 0; t <= T; ++t) ratio_sum += dmath::Log(counts_.Ratio(g, states_[t])) * kInvLn2;
  return ratio_sum;
}

// Modified rewards (the information bonus, when it is in the return) and their returns.
void AliceTrainer::Returns(int g, int T) {
  double acc = 0.0;
  for (int t = T - 1; t >= 0; --t) {
    double r = rewards_[t];
    if (c_.info_in_return && is_action_) r += c_.beta * kl_[t];
    if (c_.info_in_return && is_state_) {
      const int st = states_[t];
      r += c_.beta * kInvLn2 * (1.0 - counts_.Posterior(rho_[g], g, st) + dmath::Log(counts_.Ratio(g, st)));
    }
    acc = r + c_.gamma * acc;
    ret_[t] = acc;
  }
}

// The state regulariser's counterfactual goal rewards, with the importance-weight
// product 0..t clipped at iw_clip, and their returns.
void AliceTrainer::CounterfactualReturns(int g, int T) {
  for (int h = 0; h < G; ++h) {
    if (h == g) continue;
    double log_w = 0.0;
    for (int t = 0; t < T; ++t) {
      log_w += log_iw_[t * G + h];
      double w = dmath::Exp(log_w);
      ++cf_weights_;
      if (w > c_.iw_clip) {
        w = c_.iw_clip;
        ++clipped_;
      }
      cf_reward_[t * G + h] = w * counts_.Ratio(g, states_[t]);
    }
    double cf_acc = 0.0;
    for (int t = T - 1; t >= 0; --t) {
      cf_acc = cf_reward_[t * G + h] + c_.gamma * cf_acc;
      cf_ret_[t * G + h] = cf_acc;
    }
  }
}

// One Adam step per transition, in order, each on the already-updated parameters.
void AliceTrainer::Update(int g, int T, double eta) {
  TransitionTerms terms;
  terms.num_goals = G;
  terms.rho = rho_.data();
  terms.goal = g;
  terms.eta = eta;
  terms.value_weight = c_.value_weight;
  terms.beta_kl = is_action_ ? c_.beta : 0.0;
  terms.cf_coef = is_state_ ? cf_coef_ : nullptr;
  for (int t = 0; t < T; ++t) {
    const int st = states_[t];
    LoadLocal(st);
    float& v_param = params_[n_logits_ + g * S + st];
    const double v = v_param;
    if (posterior_) terms.rho = &base_w_[static_cast<size_t>(t) * G];
    terms.action = actions_[t];
    terms.target = ret_[t];
    terms.advantage = ret_[t] - v;
    if (is_state_) {
      for (int h = 0; h < G; ++h)
        cf_coef_[h] = h == g ? 0.0 : c_.beta * kInvLn2 * rho_[h] * cf_ret_[t * G + h];
    }
    double dv = 0.0;
    AliceTransitionLoss(std::span<const double>(local_, G * A), v, terms, dlocal_, &dv);
    for (int h = 0; h < G; ++h) {
      float* grow = &grad_[(h * S + st) * A];
      for (int a = 0; a < A; ++a) grow[a] = static_cast<float>(dlocal_[h * A + a]);
    }
    grad_[n_logits_ + g * S + st] = static_cast<float>(dv);
    adam_.StepAndClear(params_.data(), grad_.data());
  }
}

void AliceTrainer::Record(int g, int64_t start_k, int T, double ratio_sum) {
  const int holding = game_.holding(states_[T]);
  episodes_.push_back(EpisodeRecord{g, start_k, T, episode_reward_, kl_sum_, ratio_sum,
                                    holding == game_.master_holding() && holding >= 0,
                                    game_.has_keys() && holding == game_.key_holding(g)});
}

// Tail statistics: episodes starting in the last 10% of the budget (at least the last).
void AliceTrainer::Tail(AliceResult* out) const {
  const int64_t tail_start = c_.steps - c_.steps / 10;
  size_t first = episodes_.size() - 1;
  while (first > 0 && episodes_[first - 1].start_k >= tail_start) --first;
  InfoEstimate estimate(G);
  double reward_sum = 0.0;
  double length_sum = 0.0;
  double master_sum = 0.0;
  double own_sum = 0.0;
  for (size_t i = first; i < episodes_.size(); ++i) {
    const auto& e = episodes_[i];
    reward_sum += e.reward;
    length_sum += e.length;
    master_sum += e.master ? 1.0 : 0.0;
    own_sum += e.own_key ? 1.0 : 0.0;
    estimate.Add(e.goal, e.kl_sum, e.length, e.ratio_sum, e.length + 1);
  }
  const double n_tail = static_cast<double>(episodes_.size() - first);
  out->mean_reward = reward_sum / n_tail;
  out->mean_length = length_sum / n_tail;
  out->master_key_rate = master_sum / n_tail;
  out->own_key_rate = own_sum / n_tail;
  out->i_action_bits_est = estimate.ActionBits(rho_);
  out->i_state_bits_est = estimate.StateBits(rho_);
}

// Curves, thinned by bin means over episodes.
void AliceTrainer::AddCurves(AliceResult* out) const {
  const size_t n = episodes_.size();
  std::vector<double> step(n), reward(n), length(n), info_a(n), info_s(n), master(n), own(n);
  for (size_t i = 0; i < n; ++i) {
    const auto& e = episodes_[i];
    step[i] = static_cast<double>(e.start_k + e.length);
    reward[i] = e.reward;
    length[i] = e.length;
    info_a[i] = e.kl_sum / e.length;
    info_s[i] = e.ratio_sum / (e.length + 1);
    master[i] = e.master ? 1.0 : 0.0;
    own[i] = e.own_key ? 1.0 : 0.0;
  }
  out->curves.emplace_back("step", BinLast(step));
  out->curves.emplace_back("reward", BinMeans(reward));
  out->curves.emplace_back("length", BinMeans(length));
  out->curves.emplace_back("info_action_bits", BinMeans(info_a));
  out->curves.emplace_back("info_state_bits", BinMeans(info_s));
  if (game_.master_holding() >= 0) out->curves.emplace_back("master_key", BinMeans(master));
  if (game_.has_keys()) out->curves.emplace_back("own_key", BinMeans(own));
}

AliceResult AliceTrainer::Finish(int64_t steps_taken) const {
  AliceResult out;
  out.num_goals = G;
  out.num_states = S;
  out.logits.assign(params_.begin(), params_.begin() + n_logits_);
  out.values.assign(params_.begin() + n_logits_, params_.end());
  out.policy.resize(n_logits_);
  for (int i = 0; i < G * S; ++i) {
    double lg[A];
    double lp[A];
    for (int a = 0; a < A; ++a) lg[a] = params_[i * A + a];
    Softmax(lg, A, &out.policy[i * A], lp);
  }
  out.steps_taken = steps_taken;
  out.episodes = static_cast<int64_t>(episodes_.size());
  out.clip_rate = cf_weights_ > 0 ? static_cast<double>(clipped_) / static_cast<double>(cf_weights_) : 0.0;
  Tail(&out);
  AddCurves(&out);
  return out;
}

}  // namespace

absl::StatusOr<AliceResult> TrainAlice(const Game& game, const AliceConfig& c, const RunControl* control) {
  AliceTrainer trainer(game, c);
  int64_t k = 0;
  double next_report = 0.01;
  while (true) {
    const int64_t start_k = k;
    const double eta = AnnealedEntropy(c.entropy_start, c.entropy_end, k, c.steps);
    const int g = static_cast<int>(trainer.rng.Below(game.num_goals()));
    const int T = trainer.Rollout(g);
    k += T;
    const double ratio_sum = trainer.CountStates(g, T);
    trainer.Returns(g, T);
    if (c.regularizer == Regularizer::kState) trainer.CounterfactualReturns(g, T);
    trainer.Update(g, T, eta);
    trainer.Record(g, start_k, T, ratio_sum);
    const double fraction = std::min(1.0, static_cast<double>(k) / static_cast<double>(c.steps));
    if (control != nullptr && control->progress && (fraction >= next_report || k >= c.steps)) {
      next_report = fraction + 0.01;
      if (!control->progress(fraction)) return absl::CancelledError("alice training cancelled");
    }
    if (k >= c.steps) break;
  }
  return trainer.Finish(k);
}

}  // namespace tells
