// tells-coordinator: owns the SQLite database and schedules jobs for workers.
//
//   tells-coordinator --listen 127.0.0.1:7070 --db tells.db [--auth-file F]
//                     [--tls-cert C --tls-key K [--tls-client-ca CA]]
//
// Exit codes: 0 after a clean shutdown (SIGTERM/SIGINT), 1 when it cannot start, 2 bad usage.
#include <pthread.h>
#include <signal.h>
#include <sys/resource.h>
#include <unistd.h>

#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>

#include "CLI/CLI.hpp"
#include "common/base/files.h"
#include "common/base/process.h"
#include "common/base/sha256.h"
#include "common/base/strings.h"
#include "server/auth.h"
#include "server/log_sink.h"
#include "server/rpc_util.h"
#include "server/scheduler.h"
#include "server/services.h"
#include "server/store.h"

int main(int argc, char** argv) {
  // ~13 MB in use during a 1,000-job run; the first 4 MB are what its start needs.
  tells::SetUpProcess();
  // SIGTERM and SIGINT are held from the start, in every thread (threads inherit the
  // mask), and taken by sigwait below: a stop asked for while starting up is not lost,
  // and the main thread sleeps until then instead of polling a flag.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  CLI::App app{"tells-coordinator: schedules Alice and Bob jobs and keeps their results in SQLite"};
  std::string listen = "127.0.0.1:7070";
  std::string db = "tells.db";
  std::string auth_file, tls_cert, tls_key, tls_client_ca, port_file;
  std::string log_format = "text";
  std::string log_level = "info";
  int64_t lease_ms = 30000;
  int64_t heartbeat_ms = 5000;
  int max_attempts = 3;
  int64_t forget_workers_s = 3600;
  size_t max_sweep_jobs = 100000;
  size_t max_workers = 10000;
  int db_cache_mb = 0;
  int max_message_mb = 16;
  app.add_option("--listen", listen, "address to listen on (binds loopback unless told otherwise)");
  app.add_option("--db", db, "SQLite database file (created if missing)");
  app.add_option("--auth-file", auth_file, "tokens and roles, one `TOKEN ROLE [NAME]` per line");
  app.add_option("--tls-cert", tls_cert, "server certificate (PEM)");
  app.add_option("--tls-key", tls_key, "server private key (PEM)");
  app.add_option("--tls-client-ca", tls_client_ca, "require client certificates signed by this CA (PEM)");
  app.add_option("--port-file", port_file, "write the bound port here once listening (for port 0)");
  app.add_option("--lease-ms", lease_ms, "lease length told to workers")->check(CLI::Range(500, 3600000));
  app.add_option("--heartbeat-ms", heartbeat_ms, "heartbeat interval told to workers")
      ->check(CLI::Range(100, 600000));
  app.add_option("--forget-workers-after-s", forget_workers_s,
                 "stop tracking a worker not heard from for this long that holds no job (0: never); "
                 "`tells workers --all` still lists it")
      ->check(CLI::Range(int64_t{0}, int64_t{365} * 24 * 3600));
  app.add_option("--max-workers", max_workers,
                 "workers tracked at once; beyond it a registration forgets the longest silent stopped "
                 "or lost worker holding no job, or is refused")
      ->check(CLI::Range(size_t{1}, size_t{1000000}));
  app.add_option("--db-cache-mb", db_cache_mb,
                 "SQLite's page cache for the writing connection, in MB (0: SQLite's default, ~2 MB); "
                 "a bigger one keeps big submits into a big database from spilling to the WAL")
      ->check(CLI::Range(0, 4096));
  app.add_option("--max-attempts", max_attempts, "failed runs before a job fails for good")
      ->check(CLI::Range(1, 100));
  app.add_option("--max-sweep-jobs", max_sweep_jobs, "largest sweep accepted, in jobs")
      ->check(CLI::Range(1, 10000000));
  app.add_option("--max-message-mb", max_message_mb, "largest request accepted")->check(CLI::Range(1, 512));
  app.add_option("--log-format", log_format, "text or json")->check(CLI::IsMember({"text", "json"}));
  app.add_option("--log-level", log_level, "debug, info, warn or error")
      ->check(CLI::IsMember({"debug", "info", "warn", "error"}));
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  if (tls_cert.empty() != tls_key.empty()) {
    std::cerr << "tells-coordinator: --tls-cert and --tls-key go together\n";
    return 2;
  }

  // Bursts of lines (a group of completions, a lease's jobs) go out in one write.
  spdlog::set_default_logger(
      std::make_shared<spdlog::logger>("tells", std::make_shared<tells::GroupedFdSink>(STDERR_FILENO)));
  spdlog::set_level(spdlog::level::from_str(log_level));
  if (log_format == "json") {
    spdlog::set_pattern(R"({"time":"%Y-%m-%dT%H:%M:%S.%e%z","level":"%l","msg":"%v"})");
  } else {
    spdlog::set_pattern("%Y-%m-%d %H:%M:%S.%e %l %v");
  }

  tells::Auth auth;
  if (!auth_file.empty()) {
    auto a = tells::Auth::FromFile(auth_file);
    if (!a.ok()) {
      std::cerr << "tells-coordinator: " << a.status().message() << "\n";
      return 2;
    }
    auth = *a;
  }
  auto store = tells::OpenSqliteStore(db, tells::SqliteOptions{db_cache_mb});
  if (!store.ok()) {
    std::cerr << "tells-coordinator: " << store.status().message() << "\n";
    return 1;
  }
  tells::SchedulerOptions options;
  options.lease_ms = lease_ms;
  options.heartbeat_ms = heartbeat_ms;
  options.max_attempts = max_attempts;
  options.forget_workers_ms = 1000 * forget_workers_s;
  options.max_workers = max_workers;
  options.limits.max_jobs = max_sweep_jobs;
  auto scheduler = tells::Scheduler::Create(store->get(), options);
  if (!scheduler.ok()) {
    std::cerr << "tells-coordinator: " << db << ": " << scheduler.status().message() << "\n";
    return 1;
  }
  tells::ServiceHub hub(scheduler->get());
  (*scheduler)->SetOnPending([&hub] { hub.Wake(); });
  tells::TellsService client_service(scheduler->get(), &auth, &hub);
  tells::CompletionWriter writer(scheduler->get(), [&hub] { hub.WakeWatches(); });
  tells::WorkerService worker_service(scheduler->get(), &auth, &hub, &writer);

  std::shared_ptr<grpc::ServerCredentials> creds = grpc::InsecureServerCredentials();
  if (!tls_cert.empty()) {
    grpc::SslServerCredentialsOptions ssl;
    grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
    auto key = tells::ReadFile(tls_key, 1 << 20);
    auto cert = tells::ReadFile(tls_cert, 1 << 20);
    if (!key.ok() || !cert.ok()) {
      std::cerr << "tells-coordinator: " << (key.ok() ? cert : key).status().message() << "\n";
      return 1;
    }
    pair.private_key = *std::move(key);
    pair.cert_chain = *std::move(cert);
    ssl.pem_key_cert_pairs.push_back(pair);
    if (!tls_client_ca.empty()) {
      auto ca = tells::ReadFile(tls_client_ca, 1 << 20);
      if (!ca.ok()) {
        std::cerr << "tells-coordinator: " << ca.status().message() << "\n";
        return 1;
      }
      ssl.pem_root_certs = *std::move(ca);
      ssl.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
    }
    creds = grpc::SslServerCredentials(ssl);
  }

  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(listen, creds, &port);
  builder.SetMaxReceiveMessageSize(max_message_mb << 20);
  builder.SetMaxSendMessageSize(64 << 20);
  builder.RegisterService(&client_service);
  builder.RegisterService(&worker_service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || port == 0) {
    std::cerr << "tells-coordinator: cannot listen on " << listen << "\n";
    return 1;
  }
  if (!port_file.empty()) {
    const std::string tmp = port_file + ".tmp";
    std::ofstream(tmp) << port << "\n";
    std::rename(tmp.c_str(), port_file.c_str());
  }
  spdlog::info("listening on {} (port {}), database {}, auth {}, tls {}", listen, port, db,
               auth.enabled() ? "on" : "off", tls_cert.empty() ? "off" : "on");
  // Work every first request would otherwise wait for is done now, while the first
  // clients connect: OpenSSL sets its providers up at the first digest (~1 ms; a submit
  // hashes every job's key), and the rest of the heap is mapped in.
  (void)tells::Sha256Hex("");

  int sig = 0;
  while (sigwait(&stop_signals, &sig) != 0) {
  }
  spdlog::info("signal {}: shutting down", sig);
  hub.Stop();
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(300));
  server->Wait();
  writer.Stop();
  if (auto st = (*scheduler)->Flush(); !st.ok()) {
    spdlog::warn("leases not written at shutdown (their jobs will be re-attached): {}",
                 std::string(st.message()));
  }
  server.reset();
  spdlog::debug("server stopped; closing the database");
  // Close the database cleanly (checkpointing the WAL), then exit without running the
  // remaining static destructors: gRPC's global teardown takes ~1.5 s and has nothing to
  // save. Every result was committed before it was acknowledged.
  scheduler->reset();
  store->reset();
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  // What the run cost, for benchmarks (tests/bench/sched_bench reads the first figure).
  auto ms = [](const timeval& t) { return 1000 * static_cast<int64_t>(t.tv_sec) + t.tv_usec / 1000; };
  spdlog::info("stopped ({} ms of CPU used: {} user, {} system; {} page faults)",
               ms(usage.ru_utime) + ms(usage.ru_stime), ms(usage.ru_utime), ms(usage.ru_stime),
               usage.ru_minflt);
  spdlog::shutdown();
  std::fflush(nullptr);
  std::_Exit(0);
}
