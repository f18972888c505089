// Real processes on loopback for the integration tests: the actual tells-coordinator,
// tells-worker and tells binaries, a real SQLite file, free ports (port 0 + --port-file).
#pragma once

#include <sqlite3.h>
#include <sys/types.h>

#include <chrono>
#include <functional>
#include <string>
#include <vector>

namespace tells::testing {

// A file's whole text (ReadFile), or "" if it cannot be read.
std::string Slurp(const std::string& path);

struct CliResult {
  int code = -1;
  std::string out;
  std::string err;
};

class Stack {
 public:
  explicit Stack(const std::string& name);  // a fresh directory under the test temp dir
  ~Stack();                                 // stops whatever is still running

  const std::string& dir() const { return dir_; }
  std::string db() const { return dir_ + "/tells.db"; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  int port() const { return port_; }

  // Starts the coordinator (on `port`, or a free one when 0) and waits until it listens.
  void StartCoordinator(const std::vector<std::string>& extra = {}, int port = 0);
  void KillCoordinator(int sig);  // sends sig and reaps
  pid_t StartWorker(const std::string& name, int slots = 1, const std::vector<std::string>& extra = {});
  int KillWorker(pid_t pid, int sig);  // sends sig, waits for the exit, returns the wait status
  // Runs `tells --coordinator ADDRESS args...` (the built tells, or `program`).
  CliResult Tells(const std::vector<std::string>& args, const std::vector<std::string>& env = {},
                  const std::string& program = "") const;
  // Writes a file into the stack's directory and returns its path.
  std::string Write(const std::string& name, const std::string& text) const;

 private:
  std::string dir_;
  int port_ = 0;
  pid_t coordinator_ = -1;
  std::vector<pid_t> workers_;
};

// Polls until pred() is true; false on timeout.
bool WaitFor(const std::function<bool()>& pred, std::chrono::milliseconds timeout);
// Rows of an SQL query on a database file, each row's columns joined by '|'.
std::vector<std::string> Query(const std::string& db, const std::string& sql);

}  // namespace tells::testing
