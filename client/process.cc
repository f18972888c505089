#include "client/process.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <thread>

namespace tells {

pid_t Spawn(const std::vector<std::string>& argv, const std::string& log_path) {
  // Everything the child needs is made before it exists: it shares this process's memory
  // until it execs (vfork), so it makes system calls only, and no malloc.
  std::vector<char*> args;
  args.reserve(argv.size() + 1);
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const char* log = log_path.c_str();
  const pid_t parent = getpid();
  // vfork, not fork: a fork copies the page tables of this (threaded, gRPC-linked)
  // process, and every page either process writes afterwards is copied on its first
  // write, a page fault each. This thread waits
  // until the child has exec'd or exited; the child reports a failed exec here.
  volatile int exec_errno = 0;
  const pid_t pid = vfork();
  if (pid == 0) {
    // Child. The death signal comes when the *thread* that started it ends, so call
    // Spawn from a thread that lives as long as the child should.
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (getppid() != parent) _exit(127);
    const int fd = open(log, O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (fd >= 0) {
      dup2(fd, STDOUT_FILENO);
      dup2(fd, STDERR_FILENO);
    }
    const int devnull = open("/dev/null", O_RDONLY | O_CLOEXEC);
    if (devnull >= 0) dup2(devnull, STDIN_FILENO);
    execv(args[0], args.data());
    exec_errno = errno;
    _exit(127);
  }
  if (pid > 0 && exec_errno != 0) {
    waitpid(pid, nullptr, 0);
    errno = exec_errno;
    return -1;
  }
  return pid;
}

bool Exited(pid_t pid, int* status) { return waitpid(pid, status, WNOHANG) == pid; }

int Stop(pid_t pid, int grace_ms) {
  int status = 0;
  if (Exited(pid, &status)) return status;
  // A descriptor for the child that becomes readable when it exits (Linux 5.3): the
  // wait ends then, not at the next poll of a sleep loop. Where there is none, every
  // millisecond.
  const int pidfd = static_cast<int>(syscall(SYS_pidfd_open, pid, 0));
  kill(pid, SIGTERM);
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(grace_ms);
  bool exited = false;
  while (!(exited = Exited(pid, &status))) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(until - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    if (pidfd >= 0) {
      pollfd p{pidfd, POLLIN, 0};
      poll(&p, 1, static_cast<int>(std::min<int64_t>(left.count(), 100)));
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  }
  if (pidfd >= 0) close(pidfd);
  if (exited) return status;
  kill(pid, SIGKILL);
  waitpid(pid, &status, 0);
  return status;
}

std::string SelfDir() {
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string(".") : exe.parent_path().string();
}

}  // namespace tells
