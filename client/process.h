// Child processes for `tells local`: started with their output in a log file, stopped
// with SIGTERM (then SIGKILL after a grace period). Children get SIGTERM if `tells`
// itself dies (PR_SET_PDEATHSIG), so no stack is left behind.
#pragma once

#include <sys/types.h>

#include <string>
#include <vector>

namespace tells {

// Starts argv[0] with the given arguments; stdout and stderr go to log_path (appended).
// Returns the pid, or -1 (errno set) if it could not be started.
pid_t Spawn(const std::vector<std::string>& argv, const std::string& log_path);
// SIGTERM, wait up to grace_ms, then SIGKILL. Returns the exit status (as waitpid).
int Stop(pid_t pid, int grace_ms);
// True if the process has exited (reaps it); *status receives its status.
bool Exited(pid_t pid, int* status);
// Directory of the running executable (to find tells-coordinator and tells-worker).
std::string SelfDir();

}  // namespace tells
