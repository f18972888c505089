// Coordinator throughput (docs/performance.md): simulated workers (tests/bench/sim_fleet.h)
// lease and complete jobs with small results against a real tells-coordinator on
// loopback with a real SQLite file; every completion is persisted before it is
// acknowledged. Prints completions per second and lease latency percentiles, then the
// coordinator's peak memory with the jobs stored. With --fleet, instead: fleets of that
// many workers, each job "trained" for a drawn time with heartbeats, held for --seconds:
// completions per second, lease and heartbeat latency, coordinator CPU and memory.
//
//   build/tests/bench/service_bench [--workers 64] [--jobs 10000] [--big 100000] [--page 5000]
//                              [--coordinator PATH]  (another build's, to compare the two)
//                              [--db-cache-mb N]     (the coordinator's SQLite page cache)
//   build/tests/bench/service_bench --fleet 64,256,1000 [--job-ms 100-2000] [--seconds 30]
#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/process.h"
#include "tells/v1/tells.grpc.pb.h"
#include "tests/bench/sim_fleet.h"

namespace {

using namespace tells::bench;  // NOLINT(google-build-using-namespace): a benchmark's main

std::string coordinator_bin = TELLS_COORDINATOR_BIN;  // --coordinator: another build's
std::string db_cache_mb = "0";                        // --db-cache-mb: the coordinator's

Coordinator Start(const std::string& dir, const std::string& db) {
  std::vector<std::string> extra;
  if (db_cache_mb != "0") extra = {"--db-cache-mb", db_cache_mb};  // builds from before the flag refuse it
  return StartCoordinator(coordinator_bin, dir, db, extra);
}

// `workers` simulated workers until `opts` says stop; their statistics merged.
SimStats RunFleet(const std::string& address, int workers, const SimOptions& opts,
                  std::atomic<int>* completed) {
  std::vector<SimStats> each(workers);
  std::vector<std::thread> threads;
  threads.reserve(workers);
  for (int w = 0; w < workers; ++w)
    threads.emplace_back([&, w] { RunSimWorker(address, w, opts, completed, &each[w]); });
  for (auto& t : threads) t.join();
  SimStats all;
  for (auto& s : each) {
    all.lease_ms.insert(all.lease_ms.end(), s.lease_ms.begin(), s.lease_ms.end());
    all.heartbeat_ms.insert(all.heartbeat_ms.end(), s.heartbeat_ms.begin(), s.heartbeat_ms.end());
    all.first_lease_ms.insert(all.first_lease_ms.end(), s.first_lease_ms.begin(), s.first_lease_ms.end());
    all.registered += s.registered;
  }
  return all;
}

// A fleet of `workers` held for `seconds` on jobs of [lo, hi] ms.
void FleetRound(const std::string& dir, int workers, int lo, int hi, int seconds) {
  Coordinator c = Start(dir, dir + "/fleet" + std::to_string(workers) + ".db");
  // About a job a second a worker (jobs average 1.05 s), in sweeps of at most 100,000 seeds.
  auto channel = grpc::CreateChannel(c.address, grpc::InsecureChannelCredentials());
  for (int left = workers * (seconds + 10); left > 0; left -= 100000)
    SubmitAlices(channel, std::min(left, 100000));
  std::atomic<int> completed{0};
  SimOptions opts;
  opts.job_ms_lo = lo;
  opts.job_ms_hi = hi;
  opts.measure_from = Clock::now() + std::chrono::seconds(5);
  opts.until = opts.measure_from + std::chrono::seconds(seconds);
  const double cpu0 = CpuSeconds(c.pid);
  const double sim_cpu0 = CpuSeconds(getpid());
  const auto t0 = Clock::now();
  const SimStats s = RunFleet(c.address, workers, opts, &completed);
  const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  const double cpu = CpuSeconds(c.pid) - cpu0;
  const double sim_cpu = CpuSeconds(getpid()) - sim_cpu0;
  std::printf(
      "fleet %d (%d registered), jobs %d-%d ms, %.0f s: %.0f completions/s; lease p50 %.2f p90 %.2f "
      "p99 %.2f ms; heartbeat p99 %.2f ms (%zu); coordinator CPU %.0f%% of a core, RSS %.1f MB (peak %.1f "
      "MB); simulator CPU %.0f%%; the fleet's first leases, all at once: p50 %.1f max %.1f ms\n",
      workers, s.registered, lo, hi, wall, completed.load() / wall, Percentile(s.lease_ms, 0.5),
      Percentile(s.lease_ms, 0.9), Percentile(s.lease_ms, 0.99), Percentile(s.heartbeat_ms, 0.99),
      s.heartbeat_ms.size(), 100.0 * cpu / wall, StatusKb(c.pid, "VmRSS:") / 1024.0,
      StatusKb(c.pid, "VmHWM:") / 1024.0, 100.0 * sim_cpu / wall, Percentile(s.first_lease_ms, 0.5),
      Percentile(s.first_lease_ms, 1.0));
  std::fflush(stdout);
  tells::Stop(c.pid, 10000);
}

}  // namespace

int main(int argc, char** argv) {
  int workers = 64, jobs = 10000, big = 100000, page_jobs = 5000, seconds = 30, lo = 100, hi = 2000;
  std::vector<int> fleet;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--workers") workers = std::stoi(argv[i + 1]);
    if (a == "--jobs") jobs = std::stoi(argv[i + 1]);
    if (a == "--big") big = std::stoi(argv[i + 1]);
    if (a == "--page") page_jobs = std::stoi(argv[i + 1]);
    if (a == "--coordinator") coordinator_bin = argv[i + 1];
    if (a == "--db-cache-mb") db_cache_mb = argv[i + 1];
    if (a == "--seconds") seconds = std::stoi(argv[i + 1]);
    if (a == "--job-ms") std::sscanf(argv[i + 1], "%d-%d", &lo, &hi);
    if (a == "--fleet") {
      std::istringstream list(argv[i + 1]);
      for (std::string n; std::getline(list, n, ',');) fleet.push_back(std::stoi(n));
    }
  }
  const std::string dir =
      std::filesystem::temp_directory_path() / ("tells-bench-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  if (!fleet.empty()) {
    for (int n : fleet) FleetRound(dir, n, lo, hi, seconds);
    std::filesystem::remove_all(dir);
    return 0;
  }

  // Throughput.
  Coordinator c = Start(dir, dir + "/throughput.db");
  auto channel = grpc::CreateChannel(c.address, grpc::InsecureChannelCredentials());
  SubmitAlices(channel, jobs);
  std::atomic<int> completed{0};
  SimOptions opts;
  opts.jobs = jobs;
  const auto start = Clock::now();
  const SimStats stats = RunFleet(c.address, workers, opts, &completed);
  const double secs = std::chrono::duration<double>(Clock::now() - start).count();
  std::printf("workers %d, jobs %d: %d completions in %.2f s = %.0f completions/s\n", workers, jobs,
              completed.load(), secs, completed.load() / secs);
  std::printf("lease latency (granted leases): p50 %.2f ms, p99 %.2f ms, max %.2f ms\n",
              Percentile(stats.lease_ms, 0.5), Percentile(stats.lease_ms, 0.99),
              Percentile(stats.lease_ms, 1.0));
  // All their results, as `tells results` asks for them: page by page.
  {
    auto stub = tells::v1::Tells::NewStub(channel);
    tells::v1::SweepPage page;
    page.set_sweep_id(1);
    page.set_max_jobs(page_jobs);
    int pages = 0;
    size_t got = 0;
    const auto t0 = Clock::now();
    while (true) {
      tells::v1::ResultsReply reply;
      auto ctx = Ctx(120);
      const auto st = stub->Results(ctx.get(), page, &reply);
      if (!st.ok()) {
        std::printf("results: %s\n", st.error_message().c_str());
        break;
      }
      ++pages;
      for (const auto& j : reply.jobs()) got += j.metrics().empty() ? 0 : 1;
      if (!reply.more() || reply.jobs().empty()) break;
      page.set_after_job(reply.jobs(reply.jobs_size() - 1).id());
    }
    std::printf(
        "results of the %zu jobs in %d pages: %.0f ms; coordinator RSS %.1f MB (peak so far %.1f MB)\n", got,
        pages, std::chrono::duration<double, std::milli>(Clock::now() - t0).count(),
        StatusKb(c.pid, "VmRSS:") / 1024.0, StatusKb(c.pid, "VmHWM:") / 1024.0);
  }
  tells::Stop(c.pid, 5000);

  // Memory with many jobs stored (a restart loads them all).
  Coordinator m = Start(dir, dir + "/big.db");
  auto big_channel = grpc::CreateChannel(m.address, grpc::InsecureChannelCredentials());
  SubmitAlices(big_channel, big);
  std::printf("coordinator with %d jobs submitted: RSS %.1f MB (peak during the submit %.1f MB)\n", big,
              StatusKb(m.pid, "VmRSS:") / 1024.0, StatusKb(m.pid, "VmHWM:") / 1024.0);
  tells::Stop(m.pid, 5000);
  Coordinator r = Start(dir, dir + "/big.db");
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  std::printf("coordinator restarted on them: RSS %.1f MB (peak while loading %.1f MB)\n",
              StatusKb(r.pid, "VmRSS:") / 1024.0, StatusKb(r.pid, "VmHWM:") / 1024.0);
  tells::Stop(r.pid, 5000);
  std::filesystem::remove_all(dir);
  return 0;
}
