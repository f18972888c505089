#include "tests/bench/sim_fleet.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>
#include <thread>

#include "client/process.h"
#include "common/job/job.h"
#include "common/job/result.h"

namespace tells::bench {
namespace {

// A valid result for a leased Alice: her normalised job, the eleven metrics of a real
// nav5x5 Alice, no curves, and a uniform policy (what a real one weighs).
v1::Result FakeResult(const v1::LeasedJob& leased) {
  static const v1::Policy uniform = [] {
    const GamePtr game = *Game::Builtin("nav5x5");
    return PolicyMessage(
        *game,
        std::vector<double>(static_cast<size_t>(game->num_goals()) * game->num_states() * kNumActions, 0.2));
  }();
  v1::Result r;
  auto spec = ParseJobText(leased.job_json(), "leased", ".");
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
  SignResult(&r);
  return r;
}

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// Trains for `ms`, heartbeating when one is due (every `every_ms`, as a worker's own
// thread does, whatever its jobs' lengths). False if a call failed.
bool Train(v1::Workers::Stub& stub, const v1::RegisterReply& reg, const v1::LeasedJob& job, int ms,
           const SimOptions& opts, Clock::time_point* next_heartbeat, SimStats* out) {
  const auto end = Clock::now() + std::chrono::milliseconds(ms);
  while (true) {
    std::this_thread::sleep_until(std::min(end, *next_heartbeat));
    if (Clock::now() >= end) return true;
    *next_heartbeat += std::chrono::milliseconds(reg.heartbeat_ms());
    v1::HeartbeatRequest hb;
    hb.set_worker_id(reg.worker_id());
    hb.set_worker_secret(reg.worker_secret());
    auto* p = hb.add_running();
    p->set_job_id(job.job_id());
    p->set_lease_id(job.lease_id());
    p->set_fraction(0.5);
    hb.set_holds_all(true);
    v1::HeartbeatReply reply;
    const auto t0 = Clock::now();
    auto ctx = Ctx(30);
    if (!stub.Heartbeat(ctx.get(), hb, &reply).ok()) return false;
    if (t0 >= opts.measure_from) out->heartbeat_ms.push_back(MsSince(t0));
  }
}

bool Stop(const SimOptions& opts, const std::atomic<int>& completed) {
  if (opts.until != Clock::time_point{} && Clock::now() >= opts.until) return true;
  return opts.jobs > 0 && completed.load() >= opts.jobs;
}

}  // namespace

Coordinator StartCoordinator(const std::string& bin, const std::string& dir, const std::string& db,
                             const std::vector<std::string>& extra) {
  const std::string port_file = dir + "/port";
  std::filesystem::remove(port_file);
  Coordinator c;
  std::vector<std::string> args = {bin,    "--listen",         "127.0.0.1:0", "--db",
                                   db,     "--port-file",      port_file,     "--log-level",
                                   "warn", "--max-sweep-jobs", "1000000"};
  args.insert(args.end(), extra.begin(), extra.end());
  c.pid = Spawn(args, dir + "/coordinator.log");
  if (c.pid < 0) {
    std::perror(bin.c_str());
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

int64_t SubmitAlices(const std::shared_ptr<grpc::Channel>& ch, int jobs) {
  auto stub = v1::Tells::NewStub(ch);
  v1::SubmitRequest req;
  req.set_sweep_yaml("name: bench\ngame: nav5x5\nalice:\n  steps: 1\n  seeds: " + std::to_string(jobs) +
                     "\n");
  req.set_source("bench.yaml");
  v1::SubmitReply reply;
  auto ctx = Ctx(600);
  const auto st = stub->Submit(ctx.get(), req, &reply);
  if (!st.ok()) {
    std::cerr << "submit: " << st.error_message() << "\n";
    std::exit(1);
  }
  return reply.sweep().id();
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

double CpuSeconds(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t close = text.rfind(')');  // the command may hold spaces
  if (close == std::string::npos) return 0.0;
  std::istringstream rest(text.substr(close + 2));
  std::string field;
  double utime = 0, stime = 0;
  for (int i = 3; i <= 15 && rest >> field; ++i) {
    if (i == 14) utime = std::stod(field);
    if (i == 15) stime = std::stod(field);
  }
  return (utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

void RunSimWorker(const std::string& address, int w, const SimOptions& opts, std::atomic<int>* completed,
                  SimStats* out) {
  grpc::ChannelArguments args;
  args.SetInt("bench_worker", w);  // one connection per simulated worker
  auto stub =
      v1::Workers::NewStub(grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args));
  v1::RegisterRequest rr;
  rr.set_name("sim" + std::to_string(w));
  rr.set_slots(1);
  v1::RegisterReply reg;
  auto rctx = Ctx(60);
  if (!stub->Register(rctx.get(), rr, &reg).ok()) return;
  out->registered = 1;
  std::mt19937 draw(static_cast<unsigned>(w) + 1);
  std::uniform_int_distribution<int> job_ms(opts.job_ms_lo, std::max(opts.job_ms_lo, opts.job_ms_hi));
  // Spread over the interval, as workers started at different times are.
  auto next_heartbeat = Clock::now() + std::chrono::milliseconds(draw() % std::max(1, reg.heartbeat_ms()));
  while (!Stop(opts, *completed)) {
    v1::LeaseRequest lr;
    lr.set_worker_id(reg.worker_id());
    lr.set_worker_secret(reg.worker_secret());
    lr.set_max_jobs(1);
    lr.set_wait_ms(200);
    v1::LeaseReply lease;
    const auto t0 = Clock::now();
    auto lctx = Ctx(30);
    if (!stub->Lease(lctx.get(), lr, &lease).ok()) break;
    if (lease.jobs_size() == 0) continue;
    if (out->first_lease_ms.empty()) {
      out->first_lease_ms.push_back(MsSince(t0));
    } else if (t0 >= opts.measure_from) {
      out->lease_ms.push_back(MsSince(t0));
    }
    for (const auto& j : lease.jobs()) {
      if (opts.job_ms_hi > 0 && !Train(*stub, reg, j, job_ms(draw), opts, &next_heartbeat, out)) return;
      v1::CompleteRequest cr;
      cr.set_worker_id(reg.worker_id());
      cr.set_worker_secret(reg.worker_secret());
      cr.set_job_id(j.job_id());
      cr.set_lease_id(j.lease_id());
      cr.set_key(j.key());
      *cr.mutable_result() = FakeResult(j);
      v1::CompleteReply reply;
      auto cctx = Ctx(30);
      const auto done = stub->Complete(cctx.get(), cr, &reply);
      if (!done.ok()) {
        std::fprintf(stderr, "completion refused: %s\n", done.error_message().c_str());
        std::exit(1);
      }
      if (reply.accepted()) ++*completed;
    }
  }
}

}  // namespace tells::bench
