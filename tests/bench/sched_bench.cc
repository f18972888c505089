// Scheduling overhead (docs/performance.md): a sweep of 1,000 short real jobs (~10 ms of
// training each) through `tells local` on 2 slots, against the jobs' own time on the 2
// slots: the same jobs run in one process on 2 threads (which is the back-to-back time
// divided by 2, within a percent or two, when nothing else runs).
// The benchmark's jobs take about 10 ms of training each: unless --steps is given, the
// number of training steps is chosen so that one job takes 10 ms on this machine.
// The 2 slots are one worker process's (tells local's default on 2 cores); --workers 2
// runs two workers of one slot each instead.
// --tells runs another build's tells (with its tells-coordinator and tells-worker beside it),
// to compare two builds in alternating runs.
//   build/tests/bench/sched_bench [--jobs 1000] [--steps N] [--repeat 3] [--workers 1|2] [--tells PATH]
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "nlohmann/json.hpp"
#include "worker/job/run.h"

namespace {

// Milliseconds since the epoch of a log line's leading local time, "YYYY-MM-DD HH:MM:SS.mmm"
// (the coordinator's and the worker's format); -1 if the line has none.
double LogTimeMs(const std::string& line) {
  std::tm tm{};
  int ms = 0;
  if (std::sscanf(line.c_str(), "%d-%d-%d %d:%d:%d.%d", &tm.tm_year, &tm.tm_mon, &tm.tm_mday, &tm.tm_hour,
                  &tm.tm_min, &tm.tm_sec, &ms) != 7) {
    return -1.0;
  }
  tm.tm_year -= 1900;
  tm.tm_mon -= 1;
  tm.tm_isdst = -1;
  return 1000.0 * static_cast<double>(std::mktime(&tm)) + ms;
}

// CPU time the hypervisor gave to other guests while this one's vCPUs wanted to run
// ("steal", the eighth number of /proc/stat's cpu line), summed over the vCPUs, in seconds.
double StealSeconds() {
  std::ifstream stat("/proc/stat");
  std::string cpu;
  long long v[8] = {};
  stat >> cpu;
  for (auto& x : v) stat >> x;
  if (cpu != "cpu") return 0.0;
  return static_cast<double>(v[7]) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

double NowMs() {
  return std::chrono::duration<double, std::milli>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// Where one run's time went, from its logs: before the first lease, after the last
// delivery, the pace in between, and the CPU of the programs beside the jobs.
struct Phases {
  double start_ms = -1, end_ms = -1, steady_pct = 0, coordinator_cpu_ms = -1, worker_rest_ms = 0;
  int result_calls = 0;  // the workers' CompleteBatch calls
  double steal_s = 0;    // taken by the host from the 2 vCPUs during the run
};

}  // namespace

int main(int argc, char** argv) {
  int jobs = 1000;
  int steps = 0;  // 0: calibrated to ~10 ms a job
  int repeat = 3;
  int workers = 1;  // sharing the 2 slots
  std::string tells = TELLS_CLI_BIN;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (std::string(argv[i]) == "--jobs") jobs = std::atoi(argv[i + 1]);
    if (std::string(argv[i]) == "--steps") steps = std::atoi(argv[i + 1]);
    if (std::string(argv[i]) == "--repeat") repeat = std::max(1, std::atoi(argv[i + 1]));
    if (std::string(argv[i]) == "--workers") workers = std::clamp(std::atoi(argv[i + 1]), 1, 2);
    if (std::string(argv[i]) == "--tells") tells = argv[i + 1];
  }
  using Clock = std::chrono::steady_clock;
  // CPU seconds (user + system) of this process, or of its finished children.
  auto cpu_seconds = [](int who) {
    rusage u{};
    getrusage(who, &u);
    auto sec = [](const timeval& t) {
      return static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_usec);
    };
    return sec(u.ru_utime) + sec(u.ru_stime);
  };
  auto seconds_since = [](Clock::time_point t) {
    return std::chrono::duration<double>(Clock::now() - t).count();
  };
  // The jobs' own time: parse, train, evaluate and serialise each.
  std::atomic<bool> failed{false};
  auto run = [&](int seed) {
    const nlohmann::json j = {{"role", "alice"}, {"game", "nav5x5"}, {"regularizer", "action"},
                              {"beta", 0.025},   {"seed", seed},     {"steps", steps}};
    auto spec = tells::ParseJob(j, "bench", ".");
    if (!spec.ok() || !tells::RunJob(*spec).ok()) failed = true;
  };
  auto own_on_two_threads = [&] {
    std::atomic<int> next{1};
    const auto t = Clock::now();
    const double cpu0 = cpu_seconds(RUSAGE_SELF);
    std::vector<std::thread> slots;
    slots.reserve(2);
    for (int k = 0; k < 2; ++k) {
      slots.emplace_back([&] {
        for (int seed = next++; seed <= jobs; seed = next++) run(seed);
      });
    }
    for (auto& th : slots) th.join();
    return std::make_pair(seconds_since(t), cpu_seconds(RUSAGE_SELF) - cpu0);
  };
  const std::string dir =
      std::filesystem::temp_directory_path() / ("tells-sched-" + std::to_string(getpid()));
  auto through_tells_local = [&] {
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    const std::string sweep = dir + "/sweep.yaml";
    std::ofstream(sweep)
        << "name: overhead\ngame: nav5x5\nalice:\n  regularizer: action\n  beta: 0.025\n  seeds: " << jobs
        << "\n  steps: " << steps << "\n";
    const std::string cmd = tells + " local " + sweep + " --workers " + std::to_string(workers) +
                            " --slots " + std::to_string(2 / workers) + " --db " + dir +
                            "/overhead.db --group-by '' --format csv > " + dir + "/out.txt 2>&1";
    const auto t = Clock::now();
    const double began_ms = NowMs();
    const double cpu0 = cpu_seconds(RUSAGE_CHILDREN);
    const double steal0 = StealSeconds();
    const int rc = std::system(cmd.c_str());
    const double wall = seconds_since(t);
    const double steal = StealSeconds() - steal0;
    const double ended_ms = NowMs();
    const double cpu = cpu_seconds(RUSAGE_CHILDREN) - cpu0;  // tells, the coordinator and the workers
    // What the workers' slots spent inside the jobs, and when the last result went, from
    // the workers' logs; when the first job was leased and the coordinator's CPU, from its.
    double slot_cpu = 0.0;
    double last_delivery_ms = -1.0;
    Phases ph;
    ph.steal_s = steal;
    for (int w = 0; w < workers; ++w) {
      std::ifstream log(dir + "/overhead.db.logs/worker" + std::to_string(w) + ".log");
      std::string line;
      while (std::getline(log, line)) {
        const auto at = line.find(" ms (");
        if (line.find("stopped: ran") != std::string::npos && at != std::string::npos) {
          const double in_jobs = std::atof(line.c_str() + at + 5);
          slot_cpu += in_jobs / 1000.0;
          const auto used = line.find("the process used ");
          if (used != std::string::npos) ph.worker_rest_ms += std::atof(line.c_str() + used + 17) - in_jobs;
          const auto calls = line.find("results went in ");
          if (calls != std::string::npos) ph.result_calls += std::atoi(line.c_str() + calls + 16);
        }
        if (line.find(" delivered") != std::string::npos)
          last_delivery_ms = std::max(last_delivery_ms, LogTimeMs(line));
      }
    }
    {
      std::ifstream log(dir + "/overhead.db.logs/coordinator.log");
      std::string line;
      double first_lease_ms = -1.0;
      while (std::getline(log, line)) {
        if (first_lease_ms < 0 && line.find(" leased to ") != std::string::npos)
          first_lease_ms = LogTimeMs(line);
        const auto at = line.find("stopped (");
        if (at != std::string::npos) ph.coordinator_cpu_ms = std::atof(line.c_str() + at + 9);
      }
      if (first_lease_ms > 0 && last_delivery_ms > 0 && slot_cpu > 0) {
        ph.start_ms = first_lease_ms - began_ms;
        ph.end_ms = ended_ms - last_delivery_ms;
        ph.steady_pct = 100.0 * ((last_delivery_ms - first_lease_ms) / (1000.0 * slot_cpu / 2.0) - 1.0);
      }
    }
    std::filesystem::remove_all(dir);
    if (rc != 0) {
      std::fprintf(stderr, "tells local failed\n");
      std::exit(1);
    }
    return std::make_tuple(wall, cpu, slot_cpu, ph);
  };

  if (steps <= 0) {
    // 20,000 steps took 10-12 ms on the machine the figures were first taken on.
    steps = 20000;
    const int probe = 40;
    for (int seed = 1; seed <= probe / 4; ++seed) run(seed);  // warm up
    const auto t = Clock::now();
    for (int seed = 1; seed <= probe; ++seed) run(seed);
    const double ms = 1000.0 * seconds_since(t) / probe;
    steps = std::max(1000, static_cast<int>(std::lround(20000.0 * 10.0 / ms / 1000.0)) * 1000);
    std::printf("calibration: 20000 steps take %.1f ms a job here; %d steps for ~10 ms\n", ms, steps);
  }
  const auto t0 = Clock::now();
  for (int seed = 1; seed <= jobs; ++seed) run(seed);
  const double own = seconds_since(t0);
  if (failed) return 1;
  std::printf("%d jobs of %d steps: own time %.2f s back to back (%.1f ms/job) / 2 slots = %.2f s\n", jobs,
              steps, own, 1000.0 * own / jobs, own / 2.0);
  // This machine's speed drifts by 10-20% over minutes (a shared host), so the two are
  // measured in turns and compared pairwise, in alternating order; the median pair is the
  // figure.
  std::vector<double> overheads;
  std::vector<double> same_run;  // against the jobs' CPU time measured in the same run
  std::vector<double> unstolen;  // the same, with the time the host took from the vCPUs left out
  for (int r = 0; r < repeat; ++r) {
    // Every other pair runs tells local first, so a steady drift of the machine's speed
    // favours neither side.
    std::pair<double, double> alone;
    std::tuple<double, double, double, Phases> local;
    if (r % 2 == 0) {
      alone = own_on_two_threads();
      local = through_tells_local();
    } else {
      local = through_tells_local();
      alone = own_on_two_threads();
    }
    if (failed) return 1;
    const auto [ideal, ideal_cpu] = alone;
    const auto [wall, cpu, slot_cpu, ph] = local;
    overheads.push_back(100.0 * (wall / ideal - 1.0));
    same_run.push_back(100.0 * (wall / (slot_cpu / 2.0) - 1.0));
    // Stolen time counts in no process's CPU but in the wall time: with both vCPUs busy, a
    // second taken from either delays the run by about half a second.
    unstolen.push_back(100.0 * ((wall - ph.steal_s / 2.0) / (slot_cpu / 2.0) - 1.0));
    std::printf(
        "round %d: own time on 2 threads %.2f s (%.2f s CPU); tells local --workers %d --slots %d %.2f s "
        "wall, "
        "starting and stopping the stack included (%.2f s CPU: %.2f s in the jobs, %.2f s the rest) = "
        "%+.1f%%\n",
        r + 1, ideal, ideal_cpu, workers, 2 / workers, wall, cpu, slot_cpu, cpu - slot_cpu, overheads.back());
    // Log times have millisecond resolution: the phases are a guide, the totals the figure.
    std::printf(
        "  where: %.0f ms to the first lease, %+.1f%% from it to the last delivery, %.0f ms from that "
        "to the exit; coordinator %.0f ms of CPU, worker %.0f ms beside its jobs; results in %d calls\n",
        ph.start_ms, ph.steady_pct, ph.end_ms, ph.coordinator_cpu_ms, ph.worker_rest_ms, ph.result_calls);
    // While both slots train, every CPU second spent beside the jobs is taken from them: the
    // overhead cannot be below this ratio, whatever overlaps (the start and end add to it).
    std::printf("  floor: the CPU beside the jobs is %.1f%% of the CPU in them\n",
                100.0 * (cpu - slot_cpu) / slot_cpu);
    std::printf(
        "  same run: %+.1f%%; the host took %.0f ms of the 2 vCPUs' time (steal), without it %+.1f%%\n",
        same_run.back(), 1000.0 * ph.steal_s, unstolen.back());
    std::fflush(stdout);
  }
  std::sort(overheads.begin(), overheads.end());
  std::sort(same_run.begin(), same_run.end());
  std::sort(unstolen.begin(), unstolen.end());
  std::printf("scheduling overhead, median of %d rounds: %+.1f%% against the same jobs on 2 threads alone\n",
              repeat, overheads[overheads.size() / 2]);
  // Immune to the machine's drift between the two measurements: both sides come from one run.
  std::printf(
      "                                        %+.1f%% against the jobs' own CPU time in the same run / 2\n",
      same_run[same_run.size() / 2]);
  std::printf(
      "                                        %+.1f%% the same, with the time the host took from the vCPUs "
      "left out\n",
      unstolen[unstolen.size() / 2]);
  return 0;
}
