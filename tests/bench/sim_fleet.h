// Simulated workers against a real tells-coordinator, for the service benchmark: each a
// gRPC client with a connection of its own that registers, leases one job at a time,
// "trains" it for a drawn time while heartbeating as a worker does, and completes it with
// a valid Alice result.
#pragma once

#include <grpcpp/grpcpp.h>
#include <sys/types.h>

#include <atomic>
#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "tells/v1/tells.grpc.pb.h"

namespace tells::bench {

using Clock = std::chrono::steady_clock;

struct Coordinator {
  pid_t pid = -1;
  std::string address;
};

// Starts `bin` on loopback with the database `db`, and waits until it listens.
Coordinator StartCoordinator(const std::string& bin, const std::string& dir, const std::string& db,
                             const std::vector<std::string>& extra = {});
std::unique_ptr<grpc::ClientContext> Ctx(int seconds);
// Submits a sweep of `jobs` one-step nav5x5 Alices; exits on failure.
int64_t SubmitAlices(const std::shared_ptr<grpc::Channel>& ch, int jobs);

double Percentile(std::vector<double> v, double p);
long StatusKb(pid_t pid, const std::string& field);  // a /proc/PID/status field, in kB
double CpuSeconds(pid_t pid);                        // user + system time so far

struct SimOptions {
  int job_ms_lo = 0;  // each leased job "trains" for a time drawn from [lo, hi] ms
  int job_ms_hi = 0;
  int jobs = 0;               // stop once this many completions are in
  Clock::time_point until{};  // or at this time (when set)
  // Latencies count from here on (when set): the fleet's first leases all arrive at once,
  // as no real fleet's do, and are kept apart (first_lease_ms).
  Clock::time_point measure_from{};
};

struct SimStats {
  std::vector<double> lease_ms;        // granted leases
  std::vector<double> first_lease_ms;  // each worker's first
  std::vector<double> heartbeat_ms;    // every heartbeat sent while training
  int registered = 0;
};

// One simulated worker, `w` naming it, until opts says stop. Completions are counted in
// `completed`; a refused result ends the program (it would be leased again for ever).
void RunSimWorker(const std::string& address, int w, const SimOptions& opts, std::atomic<int>* completed,
                  SimStats* out);

}  // namespace tells::bench
