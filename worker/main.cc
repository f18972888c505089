// tells-worker: runs training jobs.
//
//   tells-worker --coordinator HOST:PORT [--slots N] [--auth-file F] [--name NAME]
//   tells-worker once JOB.json [--out RESULT.json]   one job, no coordinator
//
// Exit codes: 0 ok, 1 the job (or the daemon) failed, 2 bad usage or bad input.
#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <thread>

#include "CLI/CLI.hpp"
#include "common/base/files.h"
#include "common/base/printable.h"
#include "common/base/process.h"
#include "common/base/version.h"
#include "common/net/channel.h"
#include "worker/daemon.h"
#include "worker/job/run.h"

namespace {

std::atomic<bool> g_stop{false};
int g_wake_fd = -1;  // write end of the daemon's stop pipe
void OnSignal(int /*sig*/) {
  g_stop.store(true);
  if (g_wake_fd >= 0) {
    const char c = 1;
    [[maybe_unused]] const ssize_t n = write(g_wake_fd, &c, 1);  // async-signal-safe
  }
}

int RunOnce(const std::string& job_path, const std::string& out_path) {
  auto job = tells::ParseJobFile(job_path);
  if (!job.ok()) {
    std::cerr << "tells-worker: " << job.status().message() << "\n";
    return 2;
  }
  auto result = tells::RunJob(*job);
  if (!result.ok()) {
    std::cerr << "tells-worker: job " << job_path << " failed: " << result.status().message() << "\n";
    return 1;
  }
  const std::string text = tells::ResultJson(*result).dump() + "\n";
  if (out_path.empty() || out_path == "-") {
    std::cout << text;
    return std::cout.good() ? 0 : 1;
  }
  // A crash never leaves half a result.
  if (auto st = tells::WriteFileAtomically(out_path, text); !st.ok()) {
    std::cerr << "tells-worker: " << st.message() << "\n";
    return 1;
  }
  return 0;
}

// The token: from the auth file (its first `TOKEN [ROLE ...]` line), else TELLS_TOKEN.
bool ReadToken(const std::string& auth_file, std::string* token) {
  if (auth_file.empty()) {
    if (const char* env = std::getenv("TELLS_TOKEN")) *token = env;
    return true;
  }
  std::ifstream in(auth_file);
  if (!in) return false;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ss(line);
    std::string first;
    if (ss >> first && first[0] != '#') {
      *token = first;
      return true;
    }
  }
  return false;
}

}  // namespace

int main(int argc, char** argv) {
  tells::SetUpProcess();
  CLI::App app{"tells-worker: trains Alice and Bob jobs leased from a tells coordinator"};
  app.set_version_flag("--version", tells::VersionText("tells-worker"));
  tells::DaemonOptions d;
  std::string auth_file;
  d.slots = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  if (const char* env = std::getenv("TELLS_COORDINATOR")) d.coordinator = env;
  app.add_option("--coordinator", d.coordinator, "coordinator address HOST:PORT (or TELLS_COORDINATOR)");
  app.add_option("--slots", d.slots, "concurrent jobs (default: the number of cores)")
      ->check(CLI::Range(1, 1024));
  app.add_option("--auth-file", auth_file,
                 "file whose first line starts with this worker's token (else TELLS_TOKEN)");
  app.add_option("--name", d.name, "worker name shown by `tells workers` (default: the host name)");
  app.add_option("--spool", d.spool_dir, "where finished results wait until delivered");
  tells::TlsFiles tls;
  app.add_option("--tls-ca", tls.ca, "use TLS, trusting this CA certificate (PEM)");
  app.add_option("--tls-cert", tls.cert, "client certificate (PEM), for a coordinator that asks for one");
  app.add_option("--tls-key", tls.key, "the client certificate's private key (PEM)");
  app.add_flag("--drain", d.drain, "on SIGTERM finish running jobs instead of handing them back");
  app.add_option("--health-file", d.health_file,
                 "touch this file after every answered heartbeat (for probes)");
  std::string job_path;
  std::string out_path;
  auto* once = app.add_subcommand("once", "run one job JSON file with no coordinator");
  once->add_option("job", job_path, "job JSON file")->required();
  once->add_option("--out", out_path, "result file (default: standard output)");
  app.require_subcommand(0, 1);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  if (once->parsed()) return RunOnce(job_path, out_path);

  if (d.coordinator.empty()) {
    std::cerr << "tells-worker: --coordinator (or TELLS_COORDINATOR) is required\n";
    return 2;
  }
  auto creds = tells::MakeChannelCredentials(tls);
  if (!creds.ok()) {
    std::cerr << "tells-worker: " << creds.status().message() << "\n";
    return 2;
  }
  d.credentials = *std::move(creds);
  if (!ReadToken(auth_file, &d.token)) {
    std::cerr << "tells-worker: cannot read a token from " << auth_file << "\n";
    return 2;
  }
  if (d.name.empty()) {
    char host[256] = {};
    gethostname(host, sizeof host - 1);
    d.name = host;
  }
  if (auto st = tells::CheckName(d.name); !st.ok()) {
    std::cerr << "tells-worker: --name: " << st.message() << "\n";
    return 2;
  }
  if (d.spool_dir.empty()) {
    const char* home = std::getenv("HOME");
    d.spool_dir = (std::filesystem::path(home ? home : ".") / ".cache" / "tells-worker" / d.name).string();
  }
  // The handler wakes the daemon through a pipe (the self-pipe trick): it sleeps until
  // then instead of polling the flag.
  int wake[2] = {-1, -1};
  if (pipe2(wake, O_CLOEXEC | O_NONBLOCK) == 0) {
    d.stop_fd = wake[0];
    g_wake_fd = wake[1];
  }
  std::signal(SIGTERM, OnSignal);
  std::signal(SIGINT, OnSignal);
  const int rc = tells::RunDaemon(d, &g_stop);
  // Every result is delivered or in the spool; skip gRPC's slow static teardown (~1 s).
  std::fflush(nullptr);
  std::_Exit(rc);
}
