// `tells local`: a whole stack on one machine. Starts tells-coordinator on a Unix
// socket (or a free loopback port) with an SQLite file, N tells-worker processes,
// submits the sweep, watches it, prints the results, and stops everything (also on
// Ctrl-C).
#include <signal.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <mutex>
#include <optional>
#include <thread>

#include "client/commands.h"
#include "client/process.h"
#include "client/report.h"
#include "client/results_print.h"
#include "common/base/strings.h"

namespace tells {
namespace {

namespace fs = std::filesystem;

// How often the results of finished jobs are fetched while a sweep runs.
constexpr auto kCatchUpEvery = std::chrono::milliseconds(500);

std::string FindProgram(const std::string& name) {
  const std::string dir = SelfDir();
  for (const auto& p : {fs::path(dir) / name, fs::path(dir) / ".." / "server" / name,
                        fs::path(dir) / ".." / "worker" / name}) {
    if (fs::exists(p)) return fs::canonical(p).string();
  }
  if (const char* path = std::getenv("PATH")) {
    for (auto d : Split(path, ":", true)) {
      const fs::path p = fs::path(std::string(d)) / name;
      if (fs::exists(p)) return p.string();
    }
  }
  return "";
}

std::atomic<bool> g_interrupted{false};
void OnInterrupt(int /*sig*/) { g_interrupted.store(true); }

}  // namespace

int Local(const LocalOptions& o) {
  const std::string coordinator = FindProgram("tells-coordinator");
  const std::string worker = FindProgram("tells-worker");
  if (coordinator.empty() || worker.empty()) {
    std::cerr << "tells: local: cannot find tells-coordinator and tells-worker next to tells or on PATH\n";
    return 1;
  }
  if (!fs::exists(o.file)) {
    std::cerr << "tells: local: " << o.file << ": no such file\n";
    return 2;
  }
  if (!CheckGroupBy(o.group_by)) return 2;
  // One worker process with a slot per core unless told otherwise: a second process
  // costs its own start (~25 ms of CPU loading libraries), connections, heartbeats and
  // calls, for nothing on one machine (docs/speed-history.md: ~0.2 s of CPU per 1,000 jobs).
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const int n = std::max(1, o.workers);
  const int slots = o.slots > 0 ? o.slots : std::max(1, cores / n);
  const fs::path db = fs::absolute(o.db);
  const fs::path logs = db.string() + ".logs";
  fs::create_directories(logs);
  const fs::path port_file = logs / "port";
  fs::remove(port_file);
  // The stack talks over a Unix socket beside the logs: no port to pick or collide on,
  // nothing reachable from the network, and about half of loopback TCP's cost per call.
  // Loopback TCP on a free port when the path is too long for a socket address.
  const fs::path socket = logs / "coordinator.sock";
  const bool use_socket = socket.string().size() < sizeof(sockaddr_un::sun_path) - 1;
  fs::remove(socket);
  const std::string listen = use_socket ? "unix:" + socket.string() : "127.0.0.1:0";

  signal(SIGINT, OnInterrupt);
  signal(SIGTERM, OnInterrupt);
  const pid_t coord = Spawn({coordinator, "--listen", listen, "--db", db.string(), "--port-file",
                             port_file.string(), "--heartbeat-ms", "1000", "--lease-ms", "10000"},
                            (logs / "coordinator.log").string());
  if (coord < 0) {
    std::cerr << "tells: local: cannot start " << coordinator << ": " << std::strerror(errno) << "\n";
    return 1;
  }
  // Workers start with the address they will find the coordinator at: on a Unix socket
  // that is known now, so they start beside it and register as soon as it listens (a
  // worker retries within milliseconds at first); on TCP only once it has said its port.
  std::vector<pid_t> workers;  // only started ones: a pid of -1 would signal every process
  workers.reserve(n);
  // Returns why a worker could not be started, or "".
  auto start_workers = [&](const std::string& address) -> std::string {
    for (int i = 0; i < n; ++i) {
      const pid_t w = Spawn({worker, "--coordinator", address, "--slots", std::to_string(slots), "--name",
                             Cat("local", i), "--spool", (logs / Cat("spool", i)).string()},
                            (logs / Cat("worker", i, ".log")).string());
      if (w < 0) return Cat("cannot start ", worker, ": ", std::strerror(errno));
      workers.push_back(w);
    }
    return "";
  };
  auto give_up = [&](const std::string& why) {
    for (pid_t w : workers) Stop(w, 2000);
    Stop(coord, 2000);
    std::cerr << "tells: local: " << why << "\n";
    return 1;
  };
  if (use_socket) {
    if (auto why = start_workers(listen); !why.empty()) return give_up(why);
  }
  // The client's session (its own loopback stack): made while the coordinator starts. Its
  // channel is closed before the coordinator is stopped, which would otherwise wait for it
  // to close (this client notices the coordinator's goodbye only at its next call).
  std::optional<Connection> session;
  auto open_session = [&](const std::string& address) {
    ConnectionOptions co;
    co.coordinator = address;
    session.emplace(co, grpc::InsecureChannelCredentials());
  };
  if (use_socket) open_session(listen);
  std::string port;
  for (int i = 0; i < 4000 && port.empty(); ++i) {  // up to ~4 s
    int status = 0;
    if (Exited(coord, &status)) {
      return give_up("the coordinator exited; see " + (logs / "coordinator.log").string());
    }
    std::ifstream in(port_file);
    if (in) in >> port;
    if (port.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  if (port.empty()) return give_up("the coordinator did not start listening");
  const std::string address = use_socket ? listen : "127.0.0.1:" + port;
  if (!use_socket) {
    if (auto why = start_workers(address); !why.empty()) return give_up(why);
    open_session(address);
  }
  std::cout << "tells local: coordinator on " << address << ", " << n << (n == 1 ? " worker" : " workers")
            << " of " << slots << (slots == 1 ? " slot" : " slots") << ", database " << db.string()
            << " (logs in " << logs.string() << ")\n";

  int rc = 0;
  std::jthread closer;  // closes the session at the end (joined below)
  {
    Connection& c = *session;
    std::vector<int64_t> sweep_ids;
    rc = Submit(c, SubmitOptions{o.file, 0, false}, &sweep_ids);
    for (size_t i = 0; rc == 0 && i < sweep_ids.size() && !g_interrupted; ++i) {
      const int64_t sweep_id = sweep_ids[i];
      // Watch on a thread so that Ctrl-C can cancel the sweep and stop the stack.
      std::mutex mu;
      std::condition_variable cv;
      bool finished = false;  // guarded by mu
      int watch_rc = 0;
      std::thread watcher([&] {
        const int r = Watch(c, std::to_string(sweep_id));
        std::lock_guard lock(mu);
        watch_rc = r;
        finished = true;
        cv.notify_all();
      });
      // The results of finished jobs are fetched while the sweep runs: at its end only
      // the last few are left, and the stack stops sooner.
      ResultsFollower follower(c, sweep_id);
      {
        // A signal handler cannot notify: the interrupt flag is polled, the end is not.
        std::unique_lock lock(mu);
        auto catch_up = std::chrono::steady_clock::now() + kCatchUpEvery;
        while (!finished && !g_interrupted) {
          cv.wait_for(lock, std::chrono::milliseconds(100));
          if (finished || g_interrupted || std::chrono::steady_clock::now() < catch_up) continue;
          lock.unlock();
          (void)follower.CatchUp();  // a failure shows in the final fetch
          lock.lock();
          catch_up = std::chrono::steady_clock::now() + kCatchUpEvery;
        }
      }
      bool cancel = false;
      {
        std::lock_guard lock(mu);
        cancel = g_interrupted && !finished;
      }
      if (cancel) {
        std::cerr << "\ntells local: interrupted; cancelling sweep " << sweep_id << "\n";
        Cancel(c, std::to_string(sweep_id));
      }
      watcher.join();
      rc = watch_rc;
      // The workers have nothing left to do once the last sweep is over: they stop while
      // its results are fetched and printed.
      if (i + 1 == sweep_ids.size() && !g_interrupted) {
        for (pid_t w : workers) kill(w, SIGTERM);
      }
      if (!g_interrupted) {
        std::vector<JobResult> rows;
        const grpc::Status st = follower.Finish(&rows);
        if (!st.ok()) {
          rc = ReportError("results", st);
          break;
        }
        // Once the last results are in (and no report needs them), the stack stops while
        // they are printed, and this client's session closes meanwhile on a thread of its
        // own (the coordinator's shutdown waits for its channel; its threads take a few
        // milliseconds more to wind down).
        if (i + 1 == sweep_ids.size() && o.report_dir.empty()) {
          kill(coord, SIGTERM);
          closer = std::jthread([&session] { session.reset(); });
        }
        PrintResults(rows, o.group_by_given ? o.group_by : WithVaryingConfig(rows, o.group_by), o.format,
                     std::cout);
      }
    }
    if (rc == 0 && !g_interrupted && !o.report_dir.empty()) {
      std::vector<std::string> refs;
      refs.reserve(sweep_ids.size());
      for (int64_t id : sweep_ids) refs.push_back(std::to_string(id));
      rc = Report(c, refs, o.report_dir);
    }
  }
  if (closer.joinable()) closer.join();
  std::cout << std::flush;
  // After an interrupt the workers stop first, so that they can hand their jobs back. A
  // finished sweep leaves them nothing to hand back, so then everything stops at once.
  for (pid_t w : workers) kill(w, SIGTERM);
  if (g_interrupted) {
    for (pid_t w : workers) Stop(w, 10000);
  } else {
    kill(coord, SIGTERM);
  }
  for (pid_t w : workers) Stop(w, 10000);
  Stop(coord, 10000);
  return g_interrupted ? 1 : rc;
}

}  // namespace tells
