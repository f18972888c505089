// The worker daemon: registers with a coordinator, leases jobs into `slots` runner
// threads, heartbeats their progress, and delivers results.
//
// Nothing is lost when the coordinator goes away: a result the coordinator does not
// record is kept in the spool directory and delivered when it is back, also after a
// restart of the worker (delivery.h). Calls that fail with UNAVAILABLE are retried with
// exponential backoff and jitter.
//
// On Stop() (SIGTERM): no new leases; running jobs are handed back (or, with drain,
// finished and delivered), then Run() returns.
#pragma once

#include <grpcpp/security/credentials.h>

#include <atomic>
#include <memory>
#include <string>

namespace tells {

struct DaemonOptions {
  std::string coordinator;  // host:port
  std::string token;        // bearer token, may be empty
  // From MakeChannelCredentials (common/net/channel.h), built and checked once by the caller;
  // null means plaintext.
  std::shared_ptr<grpc::ChannelCredentials> credentials;
  std::string name;
  int slots = 1;
  std::string spool_dir;
  bool drain = false;       // on stop, finish running jobs instead of handing them back
  std::string health_file;  // touched after every heartbeat the coordinator answers (for probes)
  // If set, readable once *stop is true (a signal handler writes to the other end of a
  // pipe): the daemon then waits on it instead of checking *stop every 10 ms.
  int stop_fd = -1;
};

// Runs until *stop becomes true (checked often). Returns the process exit code.
int RunDaemon(const DaemonOptions& options, const std::atomic<bool>* stop);

}  // namespace tells
