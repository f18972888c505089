// Scheduling overhead (README "Speed"): a sweep of 1,000 short real jobs (~10 ms of
// training each) through `tells local` on 2 slots, against the jobs' own time: run back
// to back in one process and divided by the 2 slots, and run in one process on 2 threads
// (the jobs' own time when two of them share the machine, as they do on 2 slots).
//   build/tests/bench/sched_bench [--jobs 1000] [--steps 20000]
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "nlohmann/json.hpp"
#include "worker/job/job.h"

int main(int argc, char** argv) {
  int jobs = 1000;
  int steps = 20000;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (std::string(argv[i]) == "--jobs") jobs = std::atoi(argv[i + 1]);
    if (std::string(argv[i]) == "--steps") steps = std::atoi(argv[i + 1]);
  }
  using Clock = std::chrono::steady_clock;
  // The jobs' own time: parse, train, evaluate and serialise each.
  std::atomic<bool> failed{false};
  auto run = [&](int seed) {
    const nlohmann::json j = {{"role", "alice"}, {"game", "nav5x5"}, {"regularizer", "action"},
                              {"beta", 0.025},   {"seed", seed},     {"steps", steps}};
    auto spec = tells::ParseJob(j, "bench", ".");
    if (!spec.ok() || !tells::RunJob(*spec).ok()) failed = true;
  };
  const auto t0 = Clock::now();
  for (int seed = 1; seed <= jobs; ++seed) run(seed);
  const double own = std::chrono::duration<double>(Clock::now() - t0).count();
  std::atomic<int> next{1};
  const auto tp = Clock::now();
  {
    std::vector<std::thread> slots;
    for (int t = 0; t < 2; ++t) {
      slots.emplace_back([&] {
        for (int seed = next++; seed <= jobs; seed = next++) run(seed);
      });
    }
    for (auto& t : slots) t.join();
  }
  const double own_parallel = std::chrono::duration<double>(Clock::now() - tp).count();
  if (failed) return 1;

  const std::string dir =
      std::filesystem::temp_directory_path() / ("tells-sched-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  const std::string sweep = dir + "/sweep.yaml";
  std::ofstream(sweep)
      << "name: overhead\ngame: nav5x5\nalice:\n  regularizer: action\n  beta: 0.025\n  seeds: " << jobs
      << "\n  steps: " << steps << "\n";
  const std::string cmd = std::string(TELLS_CLI_BIN) + " local " + sweep + " --workers 2 --db " + dir +
                          "/overhead.db --group-by '' --format csv > " + dir + "/out.txt 2>&1";
  const auto t1 = Clock::now();
  const int rc = std::system(cmd.c_str());
  const double wall = std::chrono::duration<double>(Clock::now() - t1).count();
  std::filesystem::remove_all(dir);
  if (rc != 0) {
    std::fprintf(stderr, "tells local failed\n");
    return 1;
  }
  const double ideal = own / 2.0;
  std::printf("%d jobs of %d steps: own time %.2f s back to back (%.1f ms/job) / 2 slots = %.2f s\n", jobs,
              steps, own, 1000.0 * own / jobs, ideal);
  std::printf("own time on 2 threads in one process: %.2f s\n", own_parallel);
  std::printf(
      "tells local --workers 2: %.2f s wall (includes starting and stopping the stack) = %+.1f%% over "
      "own/2, %+.1f%% over own on 2 threads\n",
      wall, 100.0 * (wall / ideal - 1.0), 100.0 * (wall / own_parallel - 1.0));
  return 0;
}
