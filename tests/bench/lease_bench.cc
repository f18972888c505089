// A lease on a coordinator that has run many sweeps (server/scheduler.h): the scheduler
// keeps every sweep ever submitted, and a lease looks only at those with a pending job.
// Each iteration leases one job of a 1,000-job sweep and hands it back, beside `finished`
// sweeps that are done (resubmissions of one finished job: reused, so done at once).
//   build/tests/bench/lease_bench
#include <benchmark/benchmark.h>

#include <string>

#include "server/scheduler.h"
#include "server/store.h"
#include "worker/job/run.h"

namespace {

void BM_LeaseBesideFinishedSweeps(benchmark::State& st) {
  const int finished = static_cast<int>(st.range(0));
  auto store = tells::NewMemoryStore();
  auto scheduler = *tells::Scheduler::Create(store.get(), tells::SchedulerOptions{});
  const std::string worker = scheduler->Register("bench", 2)->worker_id;
  const std::string one = "game: nav5x5\nalice:\n  steps: 200\n";
  if (!scheduler->Submit("name: first\n" + one, "first.yaml", 0, {}).ok()) st.SkipWithError("submit");
  const auto first = *scheduler->TryLease(worker, 1);
  auto spec = tells::ParseJobText(first[0].job_json, "bench", ".");
  auto result = spec.ok() ? tells::RunJob(*spec) : absl::StatusOr<tells::v1::Result>(spec.status());
  if (!result.ok() ||
      !scheduler->Complete(worker, first[0].job_id, first[0].lease_id, first[0].key, *result).ok()) {
    st.SkipWithError("first job");
  }
  for (int i = 1; i < finished; ++i) {
    if (!scheduler->Submit("name: done" + std::to_string(i) + "\n" + one, "done.yaml", 0, {}).ok())
      st.SkipWithError("submit");
  }
  if (!scheduler
           ->Submit("name: open\ngame: nav5x5\nalice:\n  steps: 200\n  seeds: 1000\n", "open.yaml", 0, {})
           .ok()) {
    st.SkipWithError("submit");
  }
  for (auto _ : st) {
    auto leases = scheduler->TryLease(worker, 1);
    if (!leases.ok() || leases->size() != 1) {
      st.SkipWithError("lease");
      break;
    }
    const auto& l = (*leases)[0];
    if (!scheduler->Fail(worker, l.job_id, l.lease_id, "bench", /*hand_back=*/true).ok())
      st.SkipWithError("hand back");
  }
}
BENCHMARK(BM_LeaseBesideFinishedSweeps)->Arg(1)->Arg(1000)->Arg(10000)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
