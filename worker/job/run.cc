#include "worker/job/run.h"

#include <charconv>
#include <cmath>

#include "common/base/strings.h"
#include "common/game/exact.h"
#include "common/job/result.h"
#include "worker/job/configs.h"

namespace tells {
namespace {

using ojson = nlohmann::ordered_json;

// Curve values to 7 significant digits: more than any plot needs, and a third of the text.
// The digits are printf's %.7g and read back exactly (to_chars and from_chars are both
// correctly rounded, as glibc's printf and strtod are), at a fraction of their cost: a
// job's 2,500 curve points took ~5% of a short job's time through snprintf and strtod.
double Round7(double v) {
  if (!std::isfinite(v)) return v;
  char buf[32];
  const auto end = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::general, 7).ptr;
  double out = v;
  std::from_chars(buf, end, out);
  return out;
}

ojson CurvesJson(const Curves& curves) {
  ojson out = ojson::object();
  for (const auto& [name, values] : curves) {
    ojson series = ojson::array();
    for (double v : values) series.push_back(Round7(v));
    out[name] = std::move(series);
  }
  return out;
}

absl::StatusOr<ojson> RunAlice(const JobSpec& job, const RunControl* control) {
  const Game& game = *job.game;
  const AliceConfig config = AliceConfigOf(job);
  auto trained = TrainAlice(game, config, control);
  if (!trained.ok()) return trained.status();
  const AliceResult& a = *trained;
  const ExactEval exact = EvaluateExact(game, a.policy, config.max_episode_steps);
  ojson m = ojson::object();
  m["mean_reward"] = a.mean_reward;
  m["mean_length"] = a.mean_length;
  m["i_action_bits"] = exact.i_action_bits;
  m["i_state_bits"] = exact.i_state_bits;
  if (config.base_policy == BasePolicy::kPosterior) {
    m["i_action_bits_posterior"] = exact.i_action_bits_posterior;  // what the estimate estimates then
  }
  m["i_action_bits_est"] = a.i_action_bits_est;
  m["i_state_bits_est"] = a.i_state_bits_est;
  m["exact_reward"] = exact.reward;
  m["exact_length"] = exact.length;
  m["exact_success"] = exact.success;
  if (game.master_holding() >= 0) {
    m["master_key_rate"] = a.master_key_rate;
    m["exact_master_key_rate"] = exact.master_key_rate;
  }
  if (game.has_keys()) m["own_key_rate"] = a.own_key_rate;
  if (config.regularizer == Regularizer::kState) m["clip_rate"] = a.clip_rate;
  m["steps"] = a.steps_taken;
  m["episodes"] = a.episodes;
  ojson out;
  out["metrics"] = std::move(m);
  out["curves"] = CurvesJson(a.curves);
  out["policy"] = PolicyJson(game, a.policy);
  return out;
}

absl::StatusOr<ojson> RunBob(const JobSpec& job, const RunControl* control) {
  const Game& game = *job.game;
  auto trained = TrainBob(game, job.alice_policy.pi, BobConfigOf(job), control);
  if (!trained.ok()) return trained.status();
  const BobResult& b = *trained;
  ojson m = ojson::object();
  m["normalized_length"] = b.eval.normalized_length;
  m["bob_beats_or_ties"] = b.eval.bob_beats_or_ties;
  m["alice_beats_bob"] = b.eval.alice_beats_bob;
  m["bob_reward"] = b.eval.bob_reward;
  m["bob_length"] = b.eval.bob_length;
  m["alice_reward"] = b.eval.alice_reward;
  m["alice_length"] = b.eval.alice_length;
  if (game.master_holding() >= 0) m["master_key_rate"] = b.eval.master_key_rate;
  m["steps"] = b.steps_taken;
  m["episodes"] = b.episodes;
  ojson out;
  out["metrics"] = std::move(m);
  out["curves"] = CurvesJson(b.curves);
  return out;
}

}  // namespace

absl::StatusOr<std::string> RunJob(const JobSpec& job, const RunControl* control) {
  auto body = job.role == Role::kAlice ? RunAlice(job, control) : RunBob(job, control);
  if (!body.ok()) return body.status();
  for (const auto& [name, value] : (*body)["metrics"].items()) {
    if (!value.is_number() || (value.is_number_float() && !std::isfinite(value.get<double>()))) {
      return absl::InternalError(Cat("metric ", name, " is not finite"));
    }
  }
  ojson result;
  result["job"] = job.normalized;
  result["key"] = job.key;
  result["metrics"] = std::move((*body)["metrics"]);
  result["curves"] = std::move((*body)["curves"]);
  if (body->contains("policy")) result["policy"] = std::move((*body)["policy"]);
  // The digest is of the document without it, and is its last member: the document is
  // written once, and the digest goes in before its closing brace.
  std::string text = result.dump();
  text.pop_back();
  return SignedResult(text) + "\n";
}

}  // namespace tells
