// Training speed, one job on one core (docs/performance.md). Run:
//   build/tests/bench/train_bench --benchmark_min_time=2
#include <benchmark/benchmark.h>

#include "common/game/exact.h"
#include "nlohmann/json.hpp"
#include "worker/job/configs.h"
#include "worker/job/run.h"
#include "worker/train/alice.h"
#include "worker/train/bob.h"
#include "worker/train/observer.h"

namespace tells {
namespace {

void RunAlice(benchmark::State& state, const char* game_name, Regularizer reg, int64_t steps) {
  const GamePtr g = *Game::Builtin(game_name);
  AliceConfig c = DefaultAliceConfig();
  c.regularizer = reg;
  c.beta = reg == Regularizer::kNone ? 0.0 : -0.025;
  c.steps = steps;
  uint64_t seed = 1;
  for (auto _ : state) {
    c.seed = seed++;
    auto r = TrainAlice(*g, c);
    benchmark::DoNotOptimize(r);
  }
  state.counters["steps/s"] =
      benchmark::Counter(static_cast<double>(steps), benchmark::Counter::kIsIterationInvariantRate);
}

void BM_AliceNavAction100k(benchmark::State& s) { RunAlice(s, "nav5x5", Regularizer::kAction, 100000); }
void BM_AliceNavState100k(benchmark::State& s) { RunAlice(s, "nav5x5", Regularizer::kState, 100000); }
void BM_AliceKeydoorAction250k(benchmark::State& s) { RunAlice(s, "keydoor", Regularizer::kAction, 250000); }
BENCHMARK(BM_AliceNavAction100k)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_AliceNavState100k)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_AliceKeydoorAction250k)->Unit(benchmark::kMillisecond);

// A whole short job as a worker runs it: training, exact evaluation and the result
// document (sched_bench's jobs: ~10 ms each, of which writing the document is a share).
void BM_AliceJob18k(benchmark::State& state) {
  int64_t seed = 1;
  for (auto _ : state) {
    const nlohmann::json job = {{"role", "alice"}, {"game", "nav5x5"}, {"regularizer", "action"},
                                {"beta", 0.025},   {"seed", seed++},   {"steps", 18000}};
    auto r = RunJob(*ParseJob(job, "bench", "."));
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_AliceJob18k)->Unit(benchmark::kMillisecond);

// What a worker does with a leased job's text before training: parse, validate, fill in
// the defaults, key it.
void BM_ParseAliceJob(benchmark::State& state) {
  const std::string text =
      R"({"role":"alice","game":"nav5x5","regularizer":"action","beta":0.025,"seed":7,"steps":18000})";
  for (auto _ : state) {
    auto spec = ParseJobText(text, "bench", ".");
    benchmark::DoNotOptimize(spec);
  }
}
BENCHMARK(BM_ParseAliceJob)->Unit(benchmark::kMicrosecond);

void RunBob(benchmark::State& state, const char* game_name, int eval_episodes) {
  const GamePtr g = *Game::Builtin(game_name);
  AliceConfig ac = DefaultAliceConfig();
  ac.beta = 0.025;
  ac.seed = 1;
  ac.steps = std::string(game_name) == "keydoor" ? 250000 : 100000;
  const std::vector<double> alice = TrainAlice(*g, ac)->policy;
  BobConfig c = DefaultBobConfig();
  c.eval_episodes = eval_episodes;
  uint64_t seed = 1;
  for (auto _ : state) {
    c.seed = seed++;
    auto r = TrainBob(*g, alice, c);
    benchmark::DoNotOptimize(r);
  }
  state.counters["steps/s"] = benchmark::Counter(200000.0, benchmark::Counter::kIsIterationInvariantRate);
}

// Training alone (one evaluation episode), then a whole job with the default 10k evaluation.
void BM_BobNav200k(benchmark::State& s) { RunBob(s, "nav5x5", 1); }
void BM_BobNav200kWithEval10k(benchmark::State& s) { RunBob(s, "nav5x5", 10000); }
void BM_BobKeydoor200k(benchmark::State& s) { RunBob(s, "keydoor", 1); }
BENCHMARK(BM_BobNav200k)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BobNav200kWithEval10k)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BobKeydoor200k)->Unit(benchmark::kMillisecond);

void BM_ExactEvalKeydoor(benchmark::State& state) {
  const GamePtr g = *Game::Builtin("keydoor");
  std::vector<double> pi(static_cast<size_t>(g->num_goals()) * g->num_states() * kNumActions, 0.2);
  for (auto _ : state) benchmark::DoNotOptimize(EvaluateExact(*g, pi, 100));
}
BENCHMARK(BM_ExactEvalKeydoor)->Unit(benchmark::kMicrosecond);

// An observer job's work for one Alice (10,000 episodes, the default): a hiding Alice of
// each paper game, and a goal-blind uniform one, whose every episode runs to the cap.
void RunObserver(benchmark::State& state, const char* game_name, bool trained) {
  const GamePtr g = *Game::Builtin(game_name);
  std::vector<double> pi(static_cast<size_t>(g->num_goals()) * g->num_states() * kNumActions, 0.2);
  if (trained) {
    AliceConfig ac = DefaultAliceConfig();
    ac.beta = std::string(game_name) == "keydoor" ? -0.25 : -0.025;
    ac.info_in_return = std::string(game_name) != "keydoor";
    ac.seed = 1;
    ac.steps = std::string(game_name) == "keydoor" ? 250000 : 100000;
    pi = TrainAlice(*g, ac)->policy;
  }
  const ObserverConfig c{.seed = 1, .episodes = 10000, .max_episode_steps = 100, .gamma = 0.8};
  for (auto _ : state) benchmark::DoNotOptimize(EvaluateObserver(*g, pi, c));
}
void BM_ObserverNavHiding(benchmark::State& s) { RunObserver(s, "nav5x5", true); }
void BM_ObserverKeydoorHiding(benchmark::State& s) { RunObserver(s, "keydoor", true); }
void BM_ObserverNavUniform(benchmark::State& s) { RunObserver(s, "nav5x5", false); }
BENCHMARK(BM_ObserverNavHiding)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ObserverKeydoorHiding)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ObserverNavUniform)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace tells

BENCHMARK_MAIN();
