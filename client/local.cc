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
#include "client/dashboard/server.h"
#include "client/local.h"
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

// The coordinator and the workers as child processes, and the client's session.
class Stack {
 public:
  explicit Stack(const LocalOptions& o) : o_(o), db_(fs::absolute(o.db)), logs_(db_.string() + ".logs") {}
  // Starts everything; "" or why it could not (then nothing is left running).
  std::string Start(const std::string& coordinator, const std::string& worker);
  Connection& session() { return *session_; }
  // Watches a sweep to its end (or Ctrl-C, which cancels it), its results fetched as its
  // jobs finish; prints them. The last sweep's end stops the stack while they print.
  int RunSweep(int64_t sweep_id, bool last);
  void Stop();
  void CloseSession() {
    closer_ = std::jthread([this] { session_.reset(); });
  }

 private:
  std::string StartWorkers(const std::string& worker, const std::string& address);
  std::string AwaitPort();
  std::string GiveUp(const std::string& why);
  int Watch(int64_t sweep_id, ResultsFollower* follower);

  const LocalOptions& o_;
  const fs::path db_;
  const fs::path logs_;
  int slots_ = 1;
  pid_t coord_ = -1;
  std::vector<pid_t> workers_;  // only started ones: a pid of -1 would signal every process
  // Its channel is closed before the coordinator is stopped, which would otherwise wait
  // for it to close (this client notices the coordinator's goodbye only at its next call).
  std::optional<Connection> session_;
  std::jthread closer_;  // closes the session at the end, on a thread of its own
};

std::string Stack::GiveUp(const std::string& why) {
  for (pid_t w : workers_) tells::Stop(w, 2000);
  tells::Stop(coord_, 2000);
  return why;
}

std::string Stack::StartWorkers(const std::string& worker, const std::string& address) {
  const int n = std::max(1, o_.workers);
  for (int i = 0; i < n; ++i) {
    const pid_t w = Spawn({worker, "--coordinator", address, "--slots", std::to_string(slots_), "--name",
                           Cat("local", i), "--spool", (logs_ / Cat("spool", i)).string()},
                          (logs_ / Cat("worker", i, ".log")).string());
    if (w < 0) return Cat("cannot start ", worker, ": ", std::strerror(errno));
    workers_.push_back(w);
  }
  return "";
}

// The coordinator's port, once it says it listens (up to ~4 s).
std::string Stack::AwaitPort() {
  std::string port;
  for (int i = 0; i < 4000 && port.empty(); ++i) {
    int status = 0;
    if (Exited(coord_, &status)) return "";
    std::ifstream in(logs_ / "port");
    if (in) in >> port;
    if (port.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return port;
}

std::string Stack::Start(const std::string& coordinator, const std::string& worker) {
  // One worker process with a slot per core unless told otherwise: a second process on
  // one machine costs its own start, connections, heartbeats and calls for nothing.
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const int n = std::max(1, o_.workers);
  slots_ = o_.slots > 0 ? o_.slots : std::max(1, cores / n);
  fs::create_directories(logs_);
  fs::remove(logs_ / "port");
  // The stack talks over a Unix socket beside the logs: no port to pick or collide on,
  // nothing reachable from the network. Loopback TCP on a free port when the path is too
  // long for a socket address.
  const fs::path socket = logs_ / "coordinator.sock";
  const bool use_socket = socket.string().size() < sizeof(sockaddr_un::sun_path) - 1;
  fs::remove(socket);
  const std::string listen = use_socket ? "unix:" + socket.string() : "127.0.0.1:0";
  coord_ = Spawn({coordinator, "--listen", listen, "--db", db_.string(), "--port-file",
                  (logs_ / "port").string(), "--heartbeat-ms", "1000", "--lease-ms", "10000"},
                 (logs_ / "coordinator.log").string());
  if (coord_ < 0) return Cat("cannot start ", coordinator, ": ", std::strerror(errno));
  // On a Unix socket the workers and the session start beside the coordinator and
  // connect as soon as it listens; on TCP only once it has said its port.
  auto open_session = [&](const std::string& address) {
    ConnectionOptions co;
    co.coordinator = address;
    session_.emplace(co, grpc::InsecureChannelCredentials());
  };
  if (use_socket) {
    if (auto why = StartWorkers(worker, listen); !why.empty()) return GiveUp(why);
    open_session(listen);
  }
  const std::string port = AwaitPort();
  if (port.empty()) {
    return GiveUp(Cat("the coordinator did not start listening; see ", (logs_ / "coordinator.log").string()));
  }
  const std::string address = use_socket ? listen : "127.0.0.1:" + port;
  if (!use_socket) {
    if (auto why = StartWorkers(worker, address); !why.empty()) return GiveUp(why);
    open_session(address);
  }
  std::cout << "tells local: coordinator on " << address << ", " << n << (n == 1 ? " worker" : " workers")
            << " of " << slots_ << (slots_ == 1 ? " slot" : " slots") << ", database " << db_.string()
            << " (logs in " << logs_.string() << ")\n";
  return "";
}

// Watches on a thread, so that Ctrl-C can cancel the sweep; catches up with the results
// meanwhile, so that at the end only the last few are left to fetch.
int Stack::Watch(int64_t sweep_id, ResultsFollower* follower) {
  std::mutex mu;
  std::condition_variable cv;
  bool finished = false;  // guarded by mu
  int watch_rc = 0;
  std::thread watcher([&] {
    const int r = tells::Watch(session(), std::to_string(sweep_id));
    std::lock_guard lock(mu);
    watch_rc = r;
    finished = true;
    cv.notify_all();
  });
  bool cancel = false;
  {
    // A signal handler cannot notify: the interrupt flag is polled, the end is not.
    std::unique_lock lock(mu);
    auto catch_up = std::chrono::steady_clock::now() + kCatchUpEvery;
    while (!finished && !g_interrupted) {
      cv.wait_for(lock, std::chrono::milliseconds(100));
      if (finished || g_interrupted || std::chrono::steady_clock::now() < catch_up) continue;
      lock.unlock();
      (void)follower->CatchUp();  // a failure shows in the final fetch
      lock.lock();
      catch_up = std::chrono::steady_clock::now() + kCatchUpEvery;
    }
    cancel = g_interrupted && !finished;
  }
  if (cancel) {
    std::cerr << "\ntells local: interrupted; cancelling sweep " << sweep_id << "\n";
    Cancel(session(), std::to_string(sweep_id));
  }
  watcher.join();
  return watch_rc;
}

int Stack::RunSweep(int64_t sweep_id, bool last) {
  ResultsFollower follower(session(), sweep_id);
  const int rc = Watch(sweep_id, &follower);
  if (g_interrupted) return rc;
  // The workers have nothing left to do once the last sweep is over: they stop while its
  // results are fetched and printed.
  if (last) {
    for (pid_t w : workers_) kill(w, SIGTERM);
  }
  std::vector<JobResult> rows;
  if (const grpc::Status st = follower.Finish(&rows); !st.ok()) return ReportError("results", st);
  // Once the last results are in (and no report or dashboard needs them), the coordinator stops while
  // they are printed, and this client's session closes meanwhile.
  if (last && o_.report_dir.empty() && o_.dashboard.empty()) {
    kill(coord_, SIGTERM);
    CloseSession();
  }
  PrintResults(rows, o_.group_by_given ? o_.group_by : WithVaryingConfig(rows, o_.group_by), o_.format,
               std::cout);
  return rc;
}

void Stack::Stop() {
  if (closer_.joinable()) closer_.join();
  std::cout << std::flush;
  // After an interrupt the workers stop first, so that they can hand their jobs back. A
  // finished sweep leaves them nothing to hand back, so then everything stops at once.
  for (pid_t w : workers_) kill(w, SIGTERM);
  if (g_interrupted) {
    for (pid_t w : workers_) tells::Stop(w, 10000);
  } else {
    kill(coord_, SIGTERM);
  }
  for (pid_t w : workers_) tells::Stop(w, 10000);
  tells::Stop(coord_, 10000);
}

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
  signal(SIGINT, OnInterrupt);
  signal(SIGTERM, OnInterrupt);
  Stack stack(o);
  if (auto why = stack.Start(coordinator, worker); !why.empty()) {
    std::cerr << "tells: local: " << why << "\n";
    return 1;
  }
  std::optional<dashboard::Server> board;
  std::jthread serving;
  if (!o.dashboard.empty()) {
    board.emplace(stack.session());
    if (auto why = board->Bind(o.dashboard); !why.empty()) {
      std::cerr << "tells: local: --dashboard: " << why << "\n";
      stack.Stop();
      return 2;
    }
    serving = std::jthread([&board] { board->Serve(); });
    std::cout << "tells local: dashboard on " << board->url() << "\n";
  }
  std::vector<int64_t> sweep_ids;
  int rc = Submit(stack.session(), SubmitOptions{o.file, 0, false, ""}, &sweep_ids);
  for (size_t i = 0; rc == 0 && i < sweep_ids.size() && !g_interrupted; ++i) {
    rc = stack.RunSweep(sweep_ids[i], i + 1 == sweep_ids.size());
  }
  if (rc == 0 && !g_interrupted && !o.report_dir.empty()) {
    std::vector<std::string> refs;
    refs.reserve(sweep_ids.size());
    for (int64_t id : sweep_ids) refs.push_back(std::to_string(id));
    rc = Report(stack.session(), refs, o.report_dir);
  }
  if (board) board->Stop();
  if (serving.joinable()) serving.join();
  stack.Stop();
  return g_interrupted ? 1 : rc;
}

}  // namespace tells
