// tells-coordinator: owns the SQLite database and schedules jobs for workers.
//
//   tells-coordinator --listen 127.0.0.1:7070 --db tells.db [--auth-file F]
//                     [--tls-cert C --tls-key K [--tls-client-ca CA]]
//
// Exit codes: 0 after a clean shutdown (SIGTERM/SIGINT), 1 when it cannot start, 2 bad usage.
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <pthread.h>
#include <signal.h>
#include <spdlog/spdlog.h>
#include <sys/resource.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>

#include "CLI/CLI.hpp"
#include "common/base/files.h"
#include "common/base/process.h"
#include "common/base/sha256.h"
#include "common/base/status.h"
#include "common/base/strings.h"
#include "common/base/version.h"
#include "server/auth.h"
#include "server/log_sink.h"
#include "server/scheduler.h"
#include "server/services.h"
#include "server/store.h"

namespace tells {
namespace {

struct Flags {
  std::string listen = "127.0.0.1:7070";
  std::string db = "tells.db";
  std::string auth_file, tls_cert, tls_key, tls_client_ca, port_file;
  std::string log_format = "text";
  std::string log_level = "info";
  SchedulerOptions scheduler;
  int64_t forget_workers_s = 3600;
  int db_cache_mb = 0;
  int max_message_mb = 16;
};

void AddFlags(CLI::App& app, Flags& f) {
  app.set_version_flag("--version", VersionText("tells-coordinator"));
  app.add_option("--listen", f.listen, "address to listen on (binds loopback unless told otherwise)");
  app.add_option("--db", f.db, "SQLite database file (created if missing)");
  app.add_option("--auth-file", f.auth_file, "tokens and roles, one `TOKEN ROLE [NAME]` per line");
  app.add_option("--tls-cert", f.tls_cert, "server certificate (PEM)");
  app.add_option("--tls-key", f.tls_key, "server private key (PEM)");
  app.add_option("--tls-client-ca", f.tls_client_ca, "require client certificates signed by this CA (PEM)");
  app.add_option("--port-file", f.port_file, "write the bound port here once listening (for port 0)");
  app.add_option("--lease-ms", f.scheduler.lease_ms, "lease length told to workers")
      ->check(CLI::Range(500, 3600000));
  app.add_option("--heartbeat-ms", f.scheduler.heartbeat_ms, "heartbeat interval told to workers")
      ->check(CLI::Range(100, 600000));
  app.add_option("--forget-workers-after-s", f.forget_workers_s,
                 "stop tracking a worker not heard from for this long that holds no job (0: never); "
                 "`tells workers --all` still lists it")
      ->check(CLI::Range(int64_t{0}, int64_t{365} * 24 * 3600));
  app.add_option("--max-workers", f.scheduler.max_workers,
                 "workers tracked at once; beyond it a registration forgets the longest silent stopped "
                 "or lost worker holding no job, or is refused")
      ->check(CLI::Range(size_t{1}, size_t{1000000}));
  app.add_option("--db-cache-mb", f.db_cache_mb,
                 "SQLite's page cache for the writing connection, in MB (0: SQLite's default, ~2 MB); "
                 "a bigger one keeps big submits into a big database from spilling to the WAL")
      ->check(CLI::Range(0, 4096));
  app.add_option("--max-attempts", f.scheduler.max_attempts, "failed runs before a job fails for good")
      ->check(CLI::Range(1, 100));
  app.add_option("--max-sweep-jobs", f.scheduler.limits.max_jobs, "largest sweep accepted, in jobs")
      ->check(CLI::Range(1, 10000000));
  app.add_option("--max-message-mb", f.max_message_mb, "largest request accepted")->check(CLI::Range(1, 512));
  app.add_option("--verify-fraction", f.scheduler.verify_fraction,
                 "share of jobs run again on another worker, recorded only when two runs agree (the one a "
                 "majority outvotes is quarantined); chosen by a draw from each job's key")
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--verify-seed", f.scheduler.verify_seed,
                 "seed of the draw of jobs to verify (default: a random one at every start; keep it secret "
                 "from workers)");
  app.add_option("--log-format", f.log_format, "text or json")->check(CLI::IsMember({"text", "json"}));
  app.add_option("--log-level", f.log_level, "debug, info, warn or error")
      ->check(CLI::IsMember({"debug", "info", "warn", "error"}));
}

// Bursts of lines (a group of completions, a lease's jobs) go out in one write.
void SetUpLog(const Flags& f) {
  spdlog::set_default_logger(std::make_shared<spdlog::logger>(
      "tells", std::make_shared<GroupedFdSink>(STDERR_FILENO, f.log_format == "json")));
  spdlog::set_level(spdlog::level::from_str(f.log_level));
  if (f.log_format == "json") {
    spdlog::set_pattern(R"({"time":"%Y-%m-%dT%H:%M:%S.%e%z","level":"%l","msg":"%v"})");
  } else {
    spdlog::set_pattern("%Y-%m-%d %H:%M:%S.%e %l %v");
  }
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> ServerCredentials(const Flags& f) {
  if (f.tls_cert.empty()) return grpc::InsecureServerCredentials();
  grpc::SslServerCredentialsOptions ssl;
  grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
  ASSIGN_OR_RETURN(pair.private_key, ReadFile(f.tls_key, 1 << 20));
  ASSIGN_OR_RETURN(pair.cert_chain, ReadFile(f.tls_cert, 1 << 20));
  ssl.pem_key_cert_pairs.push_back(pair);
  if (!f.tls_client_ca.empty()) {
    ASSIGN_OR_RETURN(ssl.pem_root_certs, ReadFile(f.tls_client_ca, 1 << 20));
    ssl.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
  }
  return grpc::SslServerCredentials(ssl);
}

void WritePortFile(const std::string& path, int port) {
  if (path.empty()) return;
  const std::string tmp = path + ".tmp";
  std::ofstream(tmp) << port << "\n";
  std::rename(tmp.c_str(), path.c_str());
}

// What the run cost, for benchmarks (tests/bench/sched_bench reads the first figure).
void LogStopped() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  auto ms = [](const timeval& t) { return 1000 * static_cast<int64_t>(t.tv_sec) + t.tv_usec / 1000; };
  spdlog::info("stopped ({} ms of CPU used: {} user, {} system; {} page faults)",
               ms(usage.ru_utime) + ms(usage.ru_stime), ms(usage.ru_utime), ms(usage.ru_stime),
               usage.ru_minflt);
}

// Serves until SIGTERM or SIGINT, then stops accepting, finishes the calls in flight and
// writes what the scheduler held in memory. Returns the exit code.
int Serve(const Flags& f, const Auth& auth, Scheduler* scheduler, const sigset_t& stop_signals) {
  auto creds = ServerCredentials(f);
  if (!creds.ok()) {
    std::cerr << "tells-coordinator: " << creds.status().message() << "\n";
    return 1;
  }
  ServiceHub hub(scheduler);
  scheduler->SetOnPending([&hub] { hub.Wake(); });
  TellsService client_service(scheduler, &auth, &hub);
  CompletionWriter writer(scheduler, [&hub] { hub.WakeWatches(); });
  WorkerService worker_service(scheduler, &auth, &hub, &writer);
  grpc::EnableDefaultHealthCheckService(true);
  // Server reflection lets generic clients (grpcurl, Postman, grpcio's reflection client)
  // list and call the API; it describes the services and calls none, so it takes no token.
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(f.listen, *creds, &port);
  builder.SetMaxReceiveMessageSize(f.max_message_mb << 20);
  builder.SetMaxSendMessageSize(64 << 20);
  builder.RegisterService(&client_service);
  builder.RegisterService(&worker_service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || port == 0) {
    std::cerr << "tells-coordinator: cannot listen on " << f.listen << "\n";
    return 1;
  }
  scheduler->SetOnDamaged([&server](const absl::Status& st) {
    spdlog::error("{}; health is NOT_SERVING", std::string(st.message()));
    server->GetHealthCheckService()->SetServingStatus(false);
  });
  WritePortFile(f.port_file, port);
  spdlog::info("listening on {} (port {}), database {}, auth {}, tls {}", f.listen, port, f.db,
               auth.enabled() ? "on" : "off", f.tls_cert.empty() ? "off" : "on");
  // OpenSSL sets its providers up at the first digest (a submit hashes every job's key):
  // done now, while the first clients connect.
  (void)Sha256Hex("");
  int sig = 0;
  while (sigwait(&stop_signals, &sig) != 0) {
  }
  spdlog::info("signal {}: shutting down", sig);
  hub.Stop();
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(300));
  server->Wait();
  writer.Stop();
  if (auto st = scheduler->Flush(); !st.ok()) {
    spdlog::warn("leases not written at shutdown (their jobs will be re-attached): {}",
                 std::string(st.message()));
  }
  return 0;
}

int Main(int argc, char** argv) {
  // SIGTERM and SIGINT are held from the start, in every thread (threads inherit the
  // mask), and taken by sigwait: a stop asked for while starting up is not lost.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  CLI::App app{"tells-coordinator: schedules Alice and Bob jobs and keeps their results in SQLite"};
  Flags f;
  AddFlags(app, f);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  if (f.tls_cert.empty() != f.tls_key.empty()) {
    std::cerr << "tells-coordinator: --tls-cert and --tls-key go together\n";
    return 2;
  }
  f.scheduler.forget_workers_ms = 1000 * f.forget_workers_s;
  SetUpLog(f);
  Auth auth;
  if (!f.auth_file.empty()) {
    auto a = Auth::FromFile(f.auth_file);
    if (!a.ok()) {
      std::cerr << "tells-coordinator: " << a.status().message() << "\n";
      return 2;
    }
    auth = *a;
  }
  auto store = OpenSqliteStore(f.db, SqliteOptions{.cache_mb = f.db_cache_mb});
  if (!store.ok()) {
    std::cerr << "tells-coordinator: " << store.status().message() << "\n";
    return 1;
  }
  auto scheduler = Scheduler::Create(store->get(), f.scheduler);
  if (!scheduler.ok()) {
    std::cerr << "tells-coordinator: " << f.db << ": " << scheduler.status().message() << "\n";
    return 1;
  }
  const int rc = Serve(f, auth, scheduler->get(), stop_signals);
  // The database is closed cleanly (its WAL checkpointed). Every result was committed
  // before it was acknowledged.
  scheduler->reset();
  store->reset();
  if (rc == 0) LogStopped();
  return rc;
}

}  // namespace
}  // namespace tells

int main(int argc, char** argv) {
  tells::SetUpProcess();
  const int rc = tells::Main(argc, argv);
  // gRPC's global teardown takes ~1.5 s and has nothing to save: the remaining static
  // destructors are skipped.
  spdlog::shutdown();
  std::fflush(nullptr);
  std::_Exit(rc);
}
