// The coordinator's expansion of a submitted sweep into job documents and keys
// (server/sweep.h): on the critical path of `tells local` between the coordinator's start
// and the first lease, and the bulk of a large submit's time.
#include <benchmark/benchmark.h>

#include <string>

#include "server/sweep.h"

namespace {

// sched_bench's sweep: 1,000 seeds of one Alice; with `bobs`, that many Bobs each.
std::string Sweep(int seeds, int bobs) {
  std::string yaml = "name: bench\ngame: nav5x5\nalice:\n  regularizer: action\n  beta: 0.025\n  seeds: " +
                     std::to_string(seeds) + "\n  steps: 25000\n";
  if (bobs > 0) yaml += "bob:\n  per_alice: " + std::to_string(bobs) + "\n";
  return yaml;
}

void BM_ExpandSweep(benchmark::State& s) {
  const std::string yaml = Sweep(static_cast<int>(s.range(0)), static_cast<int>(s.range(1)));
  size_t jobs = 0;
  for (auto _ : s) {
    auto plan = tells::ExpandSweep(yaml, "bench.yaml", {}, tells::SweepLimits{});
    if (!plan.ok()) s.SkipWithError("sweep refused");
    jobs = plan.ok() ? plan->size() : 0;
    benchmark::DoNotOptimize(plan);
  }
  s.counters["jobs"] = static_cast<double>(jobs);
  s.counters["us_per_job"] =
      benchmark::Counter(static_cast<double>(jobs) * static_cast<double>(s.iterations()),
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_ExpandSweep)->Args({1000, 0})->Args({100, 10})->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
