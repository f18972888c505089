#include "worker/job/run.h"

#include <cmath>

#include "common/base/strings.h"
#include "common/game/exact.h"
#include "worker/job/configs.h"

namespace tells {
namespace {

void AddMetric(v1::Result* r, std::string_view name, double value) {
  v1::Metric* m = r->add_metrics();
  m->set_name(std::string(name));
  m->set_value(value);
}

void AddCurves(v1::Result* r, const Curves& curves) {
  for (const auto& [name, values] : curves) {
    v1::Curve* c = r->add_curves();
    c->set_name(name);
    c->mutable_values()->Reserve(static_cast<int>(values.size()));
    for (double v : values) c->add_values(static_cast<float>(v));
  }
}

absl::Status RunAlice(const JobSpec& job, const RunControl* control, v1::Result* r) {
  const Game& game = *job.game;
  const AliceConfig config = AliceConfigOf(job);
  auto trained = TrainAlice(game, config, control);
  if (!trained.ok()) return trained.status();
  const AliceResult& a = *trained;
  const ExactEval exact = EvaluateExact(game, a.policy, config.max_episode_steps);
  AddMetric(r, "mean_reward", a.mean_reward);
  AddMetric(r, "mean_length", a.mean_length);
  AddMetric(r, "i_action_bits", exact.i_action_bits);
  AddMetric(r, "i_state_bits", exact.i_state_bits);
  if (config.base_policy == BasePolicy::kPosterior) {
    AddMetric(r, "i_action_bits_posterior",
              exact.i_action_bits_posterior);  // what the estimate estimates then
  }
  AddMetric(r, "i_action_bits_est", a.i_action_bits_est);
  AddMetric(r, "i_state_bits_est", a.i_state_bits_est);
  AddMetric(r, "exact_reward", exact.reward);
  AddMetric(r, "exact_length", exact.length);
  AddMetric(r, "exact_success", exact.success);
  if (game.master_holding() >= 0) {
    AddMetric(r, "master_key_rate", a.master_key_rate);
    AddMetric(r, "exact_master_key_rate", exact.master_key_rate);
  }
  if (game.has_keys()) AddMetric(r, "own_key_rate", a.own_key_rate);
  if (config.regularizer == Regularizer::kState) AddMetric(r, "clip_rate", a.clip_rate);
  AddMetric(r, "steps", static_cast<double>(a.steps_taken));
  AddMetric(r, "episodes", static_cast<double>(a.episodes));
  AddCurves(r, a.curves);
  *r->mutable_policy() = PolicyMessage(game, a.policy);
  return absl::OkStatus();
}

absl::Status RunBob(const JobSpec& job, const RunControl* control, v1::Result* r) {
  const Game& game = *job.game;
  auto trained = TrainBob(game, job.alice_policy.pi, BobConfigOf(job), control);
  if (!trained.ok()) return trained.status();
  const BobResult& b = *trained;
  AddMetric(r, "normalized_length", b.eval.normalized_length);
  AddMetric(r, "bob_beats_or_ties", b.eval.bob_beats_or_ties);
  AddMetric(r, "alice_beats_bob", b.eval.alice_beats_bob);
  AddMetric(r, "bob_reward", b.eval.bob_reward);
  AddMetric(r, "bob_length", b.eval.bob_length);
  AddMetric(r, "alice_reward", b.eval.alice_reward);
  AddMetric(r, "alice_length", b.eval.alice_length);
  if (game.master_holding() >= 0) AddMetric(r, "master_key_rate", b.eval.master_key_rate);
  AddMetric(r, "steps", static_cast<double>(b.steps_taken));
  AddMetric(r, "episodes", static_cast<double>(b.episodes));
  AddCurves(r, b.curves);
  return absl::OkStatus();
}

void AddJointStats(v1::Result* r, std::string_view prefix, const JointStats& s) {
  AddMetric(r, Cat(prefix, "normalized_length"), s.normalized_length);
  AddMetric(r, Cat(prefix, "bob_beats_or_ties"), s.bob_beats_or_ties);
  AddMetric(r, Cat(prefix, "alice_beats_bob"), s.alice_beats_bob);
  AddMetric(r, Cat(prefix, "bob_length"), s.bob_length);
  AddMetric(r, Cat(prefix, "bob_reward"), s.bob_reward);
}

absl::Status RunObserver(const JobSpec& job, const RunControl* control, v1::Result* r) {
  const Game& game = *job.game;
  const ObserverConfig config = ObserverConfigOf(job);
  const ObserverResult o = EvaluateObserver(game, job.alice_policy.pi, config);
  AddMetric(r, "observer_bits_end", o.bits.back());
  AddMetric(r, "observer_steps_to_90", o.steps_to_90);
  AddMetric(r, "observer_steps_to_90_se", o.steps_to_90_se);
  AddMetric(r, "observer_never_90", o.never_90);
  AddMetric(r, "observer_read_before_end", o.read_before_end);
  AddJointStats(r, "oracle_", o.oracle);
  AddJointStats(r, "bayes_", o.bayes);
  AddMetric(r, "bayes_over_oracle", o.bayes.normalized_length / o.oracle.normalized_length);
  AddMetric(r, "alice_reward", o.bayes.alice_reward);
  AddMetric(r, "alice_length", o.bayes.alice_length);
  if (game.master_holding() >= 0) AddMetric(r, "master_key_rate", o.bayes.master_key_rate);
  AddMetric(r, "episodes", static_cast<double>(config.episodes));
  Curves curves;
  std::vector<double> step(o.bits.size());
  for (size_t t = 0; t < step.size(); ++t) step[t] = static_cast<double>(t);
  curves.emplace_back("step", std::move(step));
  curves.emplace_back("observer_bits", o.bits);
  curves.emplace_back("observer_bits_se", o.bits_se);
  curves.emplace_back("observer_p_true", o.p_true);
  curves.emplace_back("observer_p_true_se", o.p_true_se);
  AddCurves(r, curves);
  if (control != nullptr && control->progress && !control->progress(1.0))
    return absl::CancelledError("observer cancelled");
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<v1::Result> RunJob(const JobSpec& job, const RunControl* control) {
  v1::Result r;
  r.set_job_json(job.normalized.dump());
  r.set_key(job.key);
  absl::Status st;
  switch (job.role) {
    case Role::kAlice:
      st = RunAlice(job, control, &r);
      break;
    case Role::kBob:
      st = RunBob(job, control, &r);
      break;
    case Role::kObserver:
      st = RunObserver(job, control, &r);
      break;
  }
  if (!st.ok()) return st;
  for (const v1::Metric& m : r.metrics()) {
    if (!std::isfinite(m.value())) return absl::InternalError(Cat("metric ", m.name(), " is not finite"));
  }
  SignResult(&r);
  return r;
}

}  // namespace tells
