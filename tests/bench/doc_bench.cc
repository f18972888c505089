// The coordinator's read of one result document (server/result_doc.h): every completion
// pays it, on a gRPC thread, for ~26 KB of JSON. The document is a real Alice result of
// the size sched_bench's jobs produce (24,000 steps on nav5x5, 500 curve points a series).
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <iostream>

#include "common/base/sha256.h"
#include "nlohmann/json.hpp"
#include "server/result_doc.h"
#include "worker/job/run.h"

namespace {

const std::string& Doc() {
  static const std::string doc = [] {
    const nlohmann::json j = {{"role", "alice"}, {"game", "nav5x5"}, {"regularizer", "action"},
                              {"beta", 0.025},   {"seed", 1},        {"steps", 24000}};
    auto spec = tells::ParseJob(j, "bench", ".");
    auto r = spec.ok() ? tells::RunJob(*spec) : absl::StatusOr<std::string>(spec.status());
    if (!r.ok()) {
      std::cerr << "doc_bench: " << r.status() << "\n";
      std::exit(1);
    }
    return *r;
  }();
  return doc;
}

void BM_ReadResultDocument(benchmark::State& s) {
  const std::string& doc = Doc();
  for (auto _ : s) {
    auto parts = tells::ReadResultDocument(doc);
    if (!parts.ok() || !parts->canonical) s.SkipWithError("not read on the canonical path");
    benchmark::DoNotOptimize(parts);
  }
  s.SetBytesProcessed(static_cast<int64_t>(s.iterations() * doc.size()));
  s.counters["doc_bytes"] = static_cast<double>(doc.size());
}
BENCHMARK(BM_ReadResultDocument)->Unit(benchmark::kMicrosecond);

void BM_IsJson(benchmark::State& s) {
  const std::string& doc = Doc();
  for (auto _ : s) benchmark::DoNotOptimize(tells::IsJson(doc));
  s.SetBytesProcessed(static_cast<int64_t>(s.iterations() * doc.size()));
}
BENCHMARK(BM_IsJson)->Unit(benchmark::kMicrosecond);

// One SHA-256 digest: of a job's key material (~400 bytes; a submit hashes one a job) and
// of a whole result document (the coordinator checks one a completion).
void BM_Sha256(benchmark::State& s) {
  const std::string& doc = Doc();
  const std::string data = doc.substr(0, static_cast<size_t>(s.range(0)));
  for (auto _ : s) benchmark::DoNotOptimize(tells::Sha256Hex(data));
  s.SetBytesProcessed(static_cast<int64_t>(s.iterations() * data.size()));
}
BENCHMARK(BM_Sha256)->Arg(400)->Arg(26000)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
