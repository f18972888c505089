// Coordinator throughput (docs/performance.md): 64 simulated workers lease and complete
// jobs with small results against a real tells-coordinator on loopback with a real SQLite file; every
// completion is persisted before it is acknowledged. Prints completions per second and
// lease latency percentiles, then the coordinator's peak memory with the jobs stored.
//
//   build/tests/bench/service_bench [--workers 64] [--jobs 10000] [--big 100000] [--page 5000]
//                              [--coordinator PATH]  (another build's, to compare the two)
//                              [--db-cache-mb N]     (the coordinator's SQLite page cache)
#include <grpcpp/grpcpp.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <mutex>
#include <sstream>
#include <thread>
#include <vector>

#include "client/process.h"
#include "common/base/sha256.h"
#include "common/job/job.h"
#include "common/job/result.h"
#include "nlohmann/json.hpp"
#include "tells/v1/tells.grpc.pb.h"

namespace {

using Clock = std::chrono::steady_clock;
using ojson = nlohmann::ordered_json;

struct Coordinator {
  pid_t pid = -1;
  std::string address;
};

std::string coordinator_bin = TELLS_COORDINATOR_BIN;  // --coordinator: another build's
std::string db_cache_mb = "0";                        // --db-cache-mb: the coordinator's

Coordinator Start(const std::string& dir, const std::string& db) {
  const std::string port_file = dir + "/port";
  std::filesystem::remove(port_file);
  Coordinator c;
  std::vector<std::string> args = {coordinator_bin, "--listen", "127.0.0.1:0", "--db", db,
                                   "--port-file",   port_file,  "--log-level", "warn", "--max-sweep-jobs",
                                   "1000000"};
  if (db_cache_mb != "0") {  // only then: builds from before the flag refuse it
    args.emplace_back("--db-cache-mb");
    args.push_back(db_cache_mb);
  }
  c.pid = tells::Spawn(args, dir + "/coordinator.log");
  if (c.pid < 0) {
    std::perror(coordinator_bin.c_str());
    std::exit(1);
  }
  for (int i = 0; i < 300; ++i) {
    std::ifstream in(port_file);
    int port = 0;
    if (in >> port && port > 0) {
      c.address = "127.0.0.1:" + std::to_string(port);
      return c;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::cerr << "coordinator did not start\n";
  std::exit(1);
}

std::unique_ptr<grpc::ClientContext> Ctx(int seconds) {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(seconds));
  return ctx;
}

int64_t Submit(const std::shared_ptr<grpc::Channel>& ch, int jobs) {
  auto stub = tells::v1::Tells::NewStub(ch);
  tells::v1::SubmitRequest req;
  req.set_sweep_yaml("name: bench\ngame: nav5x5\nalice:\n  steps: 1\n  seeds: " + std::to_string(jobs) +
                     "\n");
  req.set_source("bench.yaml");
  tells::v1::SubmitReply reply;
  auto ctx = Ctx(600);
  const auto st = stub->Submit(ctx.get(), req, &reply);
  if (!st.ok()) {
    std::cerr << "submit: " << st.error_message() << "\n";
    std::exit(1);
  }
  return reply.sweep().id();
}

// A valid result for a leased Alice: her normalised job, the eleven metrics of a real
// nav5x5 Alice, no curves, and a uniform policy (what a real one weighs).
tells::v1::Result FakeResult(const tells::v1::LeasedJob& leased) {
  static const tells::v1::Policy uniform = [] {
    const tells::GamePtr game = *tells::Game::Builtin("nav5x5");
    return tells::PolicyMessage(
        *game, std::vector<double>(
                   static_cast<size_t>(game->num_goals()) * game->num_states() * tells::kNumActions, 0.2));
  }();
  tells::v1::Result r;
  auto spec = tells::ParseJobText(leased.job_json(), "leased", ".");
  if (spec.ok()) r.set_job_json(spec->normalized.dump());
  r.set_key(leased.key());
  const std::pair<const char*, double> metrics[] = {
      {"mean_reward", 1.0},       {"mean_length", 4.2},      {"i_action_bits", 0.97}, {"i_state_bits", 0.45},
      {"i_action_bits_est", 0.9}, {"i_state_bits_est", 0.4}, {"exact_reward", 0.99},  {"exact_length", 4.3},
      {"exact_success", 1.0},     {"steps", 20000.0},        {"episodes", 3300.0}};
  for (const auto& [name, value] : metrics) {
    auto* m = r.add_metrics();
    m->set_name(name);
    m->set_value(value);
  }
  *r.mutable_policy() = uniform;
  tells::SignResult(&r);
  return r;
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * static_cast<double>(v.size())))];
}

long StatusKb(pid_t pid, const std::string& field) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(field, 0) == 0) return std::stol(line.substr(field.size()));
  }
  return -1;
}

}  // namespace

int main(int argc, char** argv) {
  int workers = 64, jobs = 10000, big = 100000, page_jobs = 5000;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--workers") workers = std::stoi(argv[i + 1]);
    if (a == "--jobs") jobs = std::stoi(argv[i + 1]);
    if (a == "--big") big = std::stoi(argv[i + 1]);
    if (a == "--page") page_jobs = std::stoi(argv[i + 1]);
    if (a == "--coordinator") coordinator_bin = argv[i + 1];
    if (a == "--db-cache-mb") db_cache_mb = argv[i + 1];
  }
  const std::string dir =
      std::filesystem::temp_directory_path() / ("tells-bench-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);

  // Throughput.
  Coordinator c = Start(dir, dir + "/throughput.db");
  auto channel = grpc::CreateChannel(c.address, grpc::InsecureChannelCredentials());
  Submit(channel, jobs);
  std::atomic<int> completed{0};
  std::mutex mu;
  std::vector<double> lease_ms;
  const auto start = Clock::now();
  std::vector<std::thread> threads;
  for (int w = 0; w < workers; ++w) {
    threads.emplace_back([&, w] {
      grpc::ChannelArguments args;
      args.SetInt("bench_worker", w);  // one connection per simulated worker
      auto stub = tells::v1::Workers::NewStub(
          grpc::CreateCustomChannel(c.address, grpc::InsecureChannelCredentials(), args));
      tells::v1::RegisterRequest rr;
      rr.set_name("sim" + std::to_string(w));
      rr.set_slots(1);
      tells::v1::RegisterReply reg;
      auto rctx = Ctx(30);
      if (!stub->Register(rctx.get(), rr, &reg).ok()) return;
      std::vector<double> mine;
      while (true) {
        tells::v1::LeaseRequest lr;
        lr.set_worker_id(reg.worker_id());
        lr.set_worker_secret(reg.worker_secret());
        lr.set_max_jobs(1);
        lr.set_wait_ms(200);
        tells::v1::LeaseReply lease;
        const auto t0 = Clock::now();
        auto lctx = Ctx(30);
        const auto st = stub->Lease(lctx.get(), lr, &lease);
        const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        if (!st.ok()) break;
        if (lease.jobs_size() == 0) {
          if (completed.load() >= jobs) break;
          continue;
        }
        mine.push_back(ms);
        for (const auto& j : lease.jobs()) {
          tells::v1::CompleteRequest cr;
          cr.set_worker_id(reg.worker_id());
          cr.set_worker_secret(reg.worker_secret());
          cr.set_job_id(j.job_id());
          cr.set_lease_id(j.lease_id());
          cr.set_key(j.key());
          *cr.mutable_result() = FakeResult(j);
          tells::v1::CompleteReply reply;
          auto cctx = Ctx(30);
          const auto done = stub->Complete(cctx.get(), cr, &reply);
          if (!done.ok()) {  // a refused result would be leased again for ever
            std::fprintf(stderr, "completion refused: %s\n", done.error_message().c_str());
            std::exit(1);
          }
          if (reply.accepted()) completed++;
        }
      }
      std::lock_guard lock(mu);
      lease_ms.insert(lease_ms.end(), mine.begin(), mine.end());
    });
  }
  for (auto& t : threads) t.join();
  const double secs = std::chrono::duration<double>(Clock::now() - start).count();
  std::printf("workers %d, jobs %d: %d completions in %.2f s = %.0f completions/s\n", workers, jobs,
              completed.load(), secs, completed.load() / secs);
  std::printf("lease latency (granted leases): p50 %.2f ms, p99 %.2f ms, max %.2f ms\n",
              Percentile(lease_ms, 0.5), Percentile(lease_ms, 0.99), Percentile(lease_ms, 1.0));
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
  Submit(big_channel, big);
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
