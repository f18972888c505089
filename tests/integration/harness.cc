#include "tests/integration/harness.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <thread>

#include "client/process.h"
#include "common/base/files.h"
#include "common/base/strings.h"

namespace tells::testing {

namespace fs = std::filesystem;

std::string Slurp(const std::string& path) {
  auto text = ReadFile(path);
  return text.ok() ? *std::move(text) : std::string();
}

Stack::Stack(const std::string& name) {
  dir_ = ::testing::TempDir() + "/tells-it-" + name + "-" + std::to_string(getpid());
  fs::remove_all(dir_);
  fs::create_directories(dir_);
}

Stack::~Stack() {
  for (pid_t w : workers_) Stop(w, 3000);
  if (coordinator_ > 0) Stop(coordinator_, 3000);
}

void Stack::StartCoordinator(const std::vector<std::string>& extra, int port) {
  const std::string port_file = dir_ + "/port";
  fs::remove(port_file);
  std::vector<std::string> argv = {
      TELLS_COORDINATOR_BIN, "--listen", "127.0.0.1:" + std::to_string(port), "--db", db(),
      "--port-file",         port_file};
  argv.insert(argv.end(), extra.begin(), extra.end());
  coordinator_ = Spawn(argv, dir_ + "/coordinator.log");
  ASSERT_GT(coordinator_, 0);
  const bool up = WaitFor(
      [&] {
        std::ifstream in(port_file);
        int p = 0;
        if (in >> p) port_ = p;
        return p > 0;
      },
      std::chrono::seconds(15));
  ASSERT_TRUE(up) << "coordinator did not start: " << Slurp(dir_ + "/coordinator.log");
}

void Stack::KillCoordinator(int sig) {
  ASSERT_GT(coordinator_, 0);
  kill(coordinator_, sig);
  int status = 0;
  waitpid(coordinator_, &status, 0);
  coordinator_ = -1;
}

pid_t Stack::StartWorker(const std::string& name, int slots, const std::vector<std::string>& extra) {
  std::vector<std::string> argv = {TELLS_WORKER_BIN,       "--coordinator", address(), "--slots",
                                   std::to_string(slots),  "--name",        name,      "--spool",
                                   dir_ + "/spool-" + name};
  argv.insert(argv.end(), extra.begin(), extra.end());
  const pid_t pid = Spawn(argv, dir_ + "/worker-" + name + ".log");
  if (pid > 0) {
    workers_.push_back(pid);
  } else {
    ADD_FAILURE() << "cannot start " << TELLS_WORKER_BIN;
  }
  return pid;
}

int Stack::KillWorker(pid_t pid, int sig) {
  kill(pid, sig);
  int status = 0;
  waitpid(pid, &status, 0);
  std::erase(workers_, pid);
  return status;
}

CliResult Stack::Tells(const std::vector<std::string>& args, const std::vector<std::string>& env,
                       const std::string& program) const {
  const std::string out = dir_ + "/cli.out", err = dir_ + "/cli.err";
  const pid_t pid = fork();
  if (pid == 0) {
    const int o = open(out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int e = open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(o, STDOUT_FILENO);
    dup2(e, STDERR_FILENO);
    unsetenv("TELLS_TOKEN");
    unsetenv("TELLS_COORDINATOR");
    for (const auto& kv : env) putenv(const_cast<char*>(kv.c_str()));
    std::vector<std::string> argv = {program.empty() ? TELLS_CLI_BIN : program, "--coordinator", address()};
    argv.insert(argv.end(), args.begin(), args.end());
    std::vector<char*> a;
    for (auto& s : argv) a.push_back(s.data());
    a.push_back(nullptr);
    execv(a[0], a.data());
    _exit(127);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  return CliResult{WIFEXITED(status) ? WEXITSTATUS(status) : -1, Slurp(out), Slurp(err)};
}

std::string Stack::Write(const std::string& name, const std::string& text) const {
  const std::string path = dir_ + "/" + name;
  std::ofstream(path, std::ios::binary) << text;
  return path;
}

bool WaitFor(const std::function<bool()>& pred, std::chrono::milliseconds timeout) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < until) {
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return pred();
}

std::vector<std::string> Query(const std::string& db, const std::string& sql) {
  sqlite3* h = nullptr;
  std::vector<std::string> rows;
  if (sqlite3_open_v2(db.c_str(), &h, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    sqlite3_close(h);
    return rows;
  }
  sqlite3_stmt* st = nullptr;
  if (sqlite3_prepare_v2(h, sql.c_str(), -1, &st, nullptr) == SQLITE_OK) {
    while (sqlite3_step(st) == SQLITE_ROW) {
      std::string row;
      for (int c = 0; c < sqlite3_column_count(st); ++c) {
        const auto* t = reinterpret_cast<const char*>(sqlite3_column_text(st, c));
        if (c > 0) row += '|';
        row += t ? t : "NULL";
      }
      rows.push_back(row);
    }
  }
  sqlite3_finalize(st);
  sqlite3_close(h);
  return rows;
}

}  // namespace tells::testing
