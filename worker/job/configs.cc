#include "worker/job/configs.h"

#include "nlohmann/json.hpp"

namespace tells {
namespace {

// The fields both roles share, onto either config.
template <class Config>
void SetCommon(const JobSpec& job, Config& c) {
  c.seed = static_cast<uint64_t>(job.Integer(Field::kSeed));
  c.steps = job.Integer(Field::kSteps);
  c.max_episode_steps = static_cast<int>(job.Integer(Field::kMaxEpisodeSteps));
  c.lr = job.Number(Field::kLr);
  c.adam_beta1 = job.Number(Field::kAdamBeta1);
  c.adam_beta2 = job.Number(Field::kAdamBeta2);
  c.adam_eps = job.Number(Field::kAdamEps);
  c.gamma = job.Number(Field::kGamma);
  c.value_weight = job.Number(Field::kValueWeight);
  c.entropy_start = job.Number(Field::kEntropyStart);
  c.entropy_end = job.Number(Field::kEntropyEnd);
}

Regularizer RegularizerNamed(std::string_view name) {
  for (Regularizer r : {Regularizer::kNone, Regularizer::kAction, Regularizer::kState}) {
    if (name == RegularizerName(r)) return r;
  }
  return Regularizer::kNone;  // unreachable: the schema accepts only these names
}

JobSpec DefaultJob(Role role) {
  const nlohmann::json j = {{"role", RoleName(role)}, {"game", "nav5x5"}};
  const GamePtr game = *Game::Builtin("nav5x5");
  AlicePolicy uniform;  // a Bob needs one; his defaults do not depend on it
  uniform.pi.assign(static_cast<size_t>(game->num_goals()) * game->num_states() * kNumActions, 0.2);
  return *ParseJob(j, "defaults", ".", role != Role::kAlice ? &uniform : nullptr);
}

}  // namespace

AliceConfig AliceConfigOf(const JobSpec& job) {
  AliceConfig c;
  SetCommon(job, c);
  c.regularizer = RegularizerNamed(job.Choice(Field::kRegularizer));
  c.beta = job.Number(Field::kBeta);
  c.init_std = job.Number(Field::kInitStd);
  c.info_in_return = job.Bool(Field::kInfoInReturn);
  c.iw_clip = job.Number(Field::kIwClip);
  c.base_policy = job.Choice(Field::kBasePolicy) == "posterior" ? BasePolicy::kPosterior : BasePolicy::kPrior;
  return c;
}

BobConfig BobConfigOf(const JobSpec& job) {
  BobConfig c;
  SetCommon(job, c);
  c.hidden = static_cast<int>(job.Integer(Field::kHidden));
  c.eval_episodes = static_cast<int>(job.Integer(Field::kEvalEpisodes));
  return c;
}

ObserverConfig ObserverConfigOf(const JobSpec& job) {
  ObserverConfig c;
  c.seed = static_cast<uint64_t>(job.Integer(Field::kSeed));
  c.episodes = static_cast<int>(job.Integer(Field::kEvalEpisodes));
  c.max_episode_steps = static_cast<int>(job.Integer(Field::kMaxEpisodeSteps));
  c.gamma = job.Number(Field::kGamma);
  return c;
}

AliceConfig DefaultAliceConfig() { return AliceConfigOf(DefaultJob(Role::kAlice)); }
BobConfig DefaultBobConfig() { return BobConfigOf(DefaultJob(Role::kBob)); }

}  // namespace tells
