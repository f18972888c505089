// The real service on loopback: coordinator, workers and CLI as separate processes.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <tuple>

#include "client/commands.h"
#include "client/connection.h"
#include "client/process.h"
#include "client/results.h"
#include "nlohmann/json.hpp"
#include "tells/v1/tells.grpc.pb.h"
#include "tests/integration/harness.h"
#include "worker/job/run.h"

namespace tells::testing {
namespace {

using json = nlohmann::json;

// A context for a raw call to the coordinator, with a deadline.
std::unique_ptr<grpc::ClientContext> CallContext(std::chrono::seconds timeout) {
  auto c = std::make_unique<grpc::ClientContext>();
  c->set_deadline(std::chrono::system_clock::now() + timeout);
  return c;
}

// A worker driven by the test itself: registered as `name`, then leased up to
// `max_jobs` jobs in one call. Returns the reply; `*worker_id` is its id.
v1::LeaseReply RegisterAndLease(v1::Workers::Stub* stub, const std::string& name, int max_jobs,
                                std::string* worker_id) {
  v1::RegisterRequest reg;
  reg.set_name(name);
  reg.set_slots(1);
  v1::RegisterReply me;
  EXPECT_TRUE(stub->Register(CallContext(std::chrono::seconds(20)).get(), reg, &me).ok());
  *worker_id = me.worker_id();
  v1::LeaseRequest lease;
  lease.set_worker_id(me.worker_id());
  lease.set_max_jobs(max_jobs);
  lease.set_wait_ms(1000);
  v1::LeaseReply leased;
  EXPECT_TRUE(stub->Lease(CallContext(std::chrono::seconds(20)).get(), lease, &leased).ok());
  return leased;
}

const char* kSmall = R"(name: small
game: nav5x5
alice:
  beta: [0.025, -0.025]
  steps: 20000
bob:
  per_alice: 2
  steps: 20000
  eval_episodes: 500
)";

// Long enough Bobs (~1-2 s each) that a kill lands mid-job.
const char* kLong = R"(name: long
game: nav5x5
alice:
  beta: 0.025
  steps: 20000
bob:
  per_alice: 3
  steps: 250000
  eval_episodes: 1000
)";

std::vector<std::string> Digests(const std::string& db) {
  return Query(db, "SELECT key, digest FROM results ORDER BY key");
}

// Runs a sweep without faults on one worker and returns its result digests.
std::vector<std::string> Reference(const std::string& name, const char* sweep) {
  Stack ref(name + "-ref");
  ref.StartCoordinator();
  ref.StartWorker("ref", 2);
  const auto r = ref.Tells({"submit", "--wait", ref.Write("s.yaml", sweep)});
  EXPECT_EQ(r.code, 0) << r.out << r.err;
  return Digests(ref.db());
}

TEST(Service, SmallSweepThroughTwoWorkersAndTheCli) {
  Stack s("small");
  s.StartCoordinator();
  s.StartWorker("a");
  s.StartWorker("b");
  const std::string file = s.Write("small.yaml", kSmall);
  const auto submit = s.Tells({"submit", "--wait", file});
  ASSERT_EQ(submit.code, 0) << submit.out << submit.err;
  EXPECT_NE(submit.out.find("6 jobs"), std::string::npos) << submit.out;
  EXPECT_NE(submit.out.find("done 6/6"), std::string::npos) << submit.out;

  const auto results = s.Tells({"results", "small", "--format", "json"});
  ASSERT_EQ(results.code, 0) << results.err;
  const json rows = json::parse(results.out);
  ASSERT_EQ(rows.size(), 6u);
  int alices = 0, bobs = 0;
  for (const auto& r : rows) {
    EXPECT_EQ(r["state"], "done");
    if (r["role"] == "alice") {
      ++alices;
      EXPECT_GE(r["metrics"]["exact_reward"].get<double>(), 0.5);
      EXPECT_DOUBLE_EQ(r["metrics"]["bobs"].get<double>(), 2.0);
      EXPECT_TRUE(r["metrics"].contains("bob_best_normalized_length"));
    } else {
      ++bobs;
      EXPECT_TRUE(r["metrics"].contains("normalized_length"));
      EXPECT_EQ(r["beta"], rows[r["alice_job"].get<int>() - 1]["beta"]);
    }
  }
  EXPECT_EQ(alices, 2);
  EXPECT_EQ(bobs, 4);

  const auto grouped = s.Tells({"results", "1", "--group-by", "role,beta", "--format", "csv"});
  ASSERT_EQ(grouped.code, 0) << grouped.err;
  EXPECT_NE(grouped.out.find("role,beta,n,"), std::string::npos) << grouped.out;
  EXPECT_NE(grouped.out.find("alice,0.025,1,"), std::string::npos) << grouped.out;
  EXPECT_NE(grouped.out.find("bob,-0.025,2,"), std::string::npos) << grouped.out;

  const auto policy = s.Tells({"policy", "1", "--format", "json"});
  ASSERT_EQ(policy.code, 0) << policy.err;
  const json p = json::parse(policy.out);
  EXPECT_EQ(p["game"], "nav5x5");
  EXPECT_EQ(p["pi"].size(), 2u);
  EXPECT_EQ(p["pi"][0].size(), 25u);
  EXPECT_EQ(p["job"], 1);
  EXPECT_EQ(s.Tells({"policy", "1", "--format", "text"}).code, 0);

  const auto curves = s.Tells({"curves", "3", "--format", "csv"});
  ASSERT_EQ(curves.code, 0) << curves.err;
  EXPECT_EQ(curves.out.rfind("step,normalized_length,", 0), 0u) << curves.out.substr(0, 100);

  const auto workers = s.Tells({"workers"});
  EXPECT_NE(workers.out.find("a-"), std::string::npos) << workers.out;
  EXPECT_NE(workers.out.find("b-"), std::string::npos) << workers.out;
  EXPECT_NE(s.Tells({"list"}).out.find("small"), std::string::npos);
  EXPECT_EQ(s.Tells({"status", "small"}).code, 0);

  // Resubmitting a finished sweep is free: every job is reused.
  const auto again = s.Tells({"submit", file});
  EXPECT_NE(again.out.find("6 reused"), std::string::npos) << again.out;

  const std::string backup = s.dir() + "/backup.db";
  ASSERT_EQ(s.Tells({"export", "--out", backup}).code, 0);
  EXPECT_EQ(Query(backup, "PRAGMA integrity_check"), std::vector<std::string>{"ok"});
  EXPECT_EQ(Digests(backup), Digests(s.db()));
  EXPECT_EQ(Query(backup, "SELECT COUNT(*) FROM jobs"), std::vector<std::string>{"12"});
}

TEST(Service, KilledWorkerJobIsRequeuedAndResultsAreExactlyOnceAndIdentical) {
  const auto reference = Reference("wkill", kLong);
  ASSERT_EQ(reference.size(), 4u);
  Stack s("wkill");
  s.StartCoordinator({"--lease-ms", "1500", "--heartbeat-ms", "300"});
  const pid_t victim = s.StartWorker("victim");
  ASSERT_EQ(s.Tells({"submit", s.Write("long.yaml", kLong)}).code, 0);
  // Wait until the victim is in the middle of a Bob.
  ASSERT_TRUE(
      WaitFor([&] { return !Query(s.db(), "SELECT id FROM jobs WHERE role = 'bob' AND state = 3").empty(); },
              std::chrono::seconds(30)));
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  s.KillWorker(victim, SIGKILL);
  s.StartWorker("rescuer", 2);
  const auto watch = s.Tells({"watch", "long"});
  ASSERT_EQ(watch.code, 0) << watch.out << watch.err;
  EXPECT_EQ(Digests(s.db()), reference);  // every result once, byte-identical digests
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM jobs WHERE state = 4"), std::vector<std::string>{"4"});
  EXPECT_EQ(Query(s.db(), "SELECT SUM(attempts) FROM jobs"), std::vector<std::string>{"0"});  // not a failure
}

TEST(Service, KilledCoordinatorRestartsAndTheSweepFinishes) {
  const auto reference = Reference("ckill", kLong);
  Stack s("ckill");
  s.StartCoordinator({"--lease-ms", "3000", "--heartbeat-ms", "300"});
  const int port = s.port();
  s.StartWorker("w1");
  s.StartWorker("w2");
  ASSERT_EQ(s.Tells({"submit", s.Write("long.yaml", kLong)}).code, 0);
  ASSERT_TRUE(
      WaitFor([&] { return !Query(s.db(), "SELECT id FROM jobs WHERE role = 'bob' AND state = 3").empty(); },
              std::chrono::seconds(30)));
  s.KillCoordinator(SIGKILL);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // workers keep training meanwhile
  s.StartCoordinator({"--lease-ms", "3000", "--heartbeat-ms", "300"}, port);
  const auto watch = s.Tells({"watch", "long"});
  ASSERT_EQ(watch.code, 0) << watch.out << watch.err;
  EXPECT_EQ(Digests(s.db()), reference);
  EXPECT_EQ(Query(s.db(), "PRAGMA integrity_check"), std::vector<std::string>{"ok"});
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM jobs WHERE state = 4"), std::vector<std::string>{"4"});
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM results"), std::vector<std::string>{"4"});
}

TEST(Service, BadTokensAndBadInputAreRefusedAndTheCoordinatorStaysUp) {
  Stack s("auth");
  const std::string auth = s.Write("auth.txt",
                                   "# token role name\n"
                                   "client-token-123 client alice\n"
                                   "worker-token-456 worker\n");
  s.StartCoordinator({"--auth-file", auth, "--max-message-mb", "1", "--max-sweep-jobs", "50"});
  const std::string good = s.Write("good.yaml", kSmall);

  auto r = s.Tells({"list"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("missing token"), std::string::npos) << r.err;
  r = s.Tells({"--token", "not-a-real-token", "list"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("unknown token"), std::string::npos) << r.err;
  r = s.Tells({"--token", "worker-token-456", "submit", good});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("token has role worker; this call needs role client"), std::string::npos) << r.err;

  const std::vector<std::string> env = {"TELLS_TOKEN=client-token-123"};
  r = s.Tells({"submit", s.Write("bad.yaml", "name: bad\ngame: nav5x5\nalice:\n  beta: .nan\n")}, env);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("bad.yaml:4:9: alice.beta: must be a finite number"), std::string::npos) << r.err;
  r = s.Tells({"submit", s.Write("latin1.yaml", "name: caf\xe9\ngame: nav5x5\n")}, env);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("latin1.yaml:1:10: not UTF-8 text"), std::string::npos) << r.err;
  r = s.Tells({"submit", s.Write("typo.yaml", "name: t\ngame: nav5x5\nalice:\n  regulariser: action\n")},
              env);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("typo.yaml:4:3: alice.regulariser: unknown field"), std::string::npos) << r.err;
  r = s.Tells(
      {"submit", s.Write("big.yaml", "name: big\ngame: nav5x5\nalice:\n  seeds: 40\nbob:\n  per_alice: 3\n")},
      env);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("expands to 160 jobs, more than the limit of 50"), std::string::npos) << r.err;
  // A sweep file past the coordinator's 1 MB limit is refused before it is sent.
  r = s.Tells({"submit", s.Write("huge.yaml", "name: huge\n# " + std::string(2 << 20, 'x') + "\n")}, env);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("huge.yaml: file is larger than the limit of 1048576 bytes"), std::string::npos)
      << r.err;
  r = s.Tells({"status", "no-such-sweep"}, env);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("no sweep named 'no-such-sweep'"), std::string::npos) << r.err;

  // Still up, nothing stored by the refused calls; a worker with its token runs a good sweep.
  r = s.Tells({"list"}, env);
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM sweeps"), std::vector<std::string>{"0"});
  s.StartWorker("tok", 2, {"--auth-file", s.Write("worker-token.txt", "worker-token-456\n")});
  r = s.Tells({"submit", "--wait", good}, env);
  EXPECT_EQ(r.code, 0) << r.out << r.err;
}

TEST(Service, TlsWithAServerCertificate) {
  Stack s("tls");
  const std::string cert = s.dir() + "/cert.pem", key = s.dir() + "/key.pem";
  const std::string gen =
      "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost -addext "
      "subjectAltName=IP:127.0.0.1,DNS:localhost -keyout " +
      key + " -out " + cert + " >/dev/null 2>&1";
  if (std::system(gen.c_str()) != 0) GTEST_SKIP() << "openssl cannot make a test certificate";
  s.StartCoordinator({"--tls-cert", cert, "--tls-key", key});
  // A plaintext client cannot talk to it; one that trusts the certificate can.
  const auto plain = s.Tells({"--timeout", "3", "list"});
  EXPECT_EQ(plain.code, 1) << plain.out;
  s.StartWorker("tls", 1, {"--tls-ca", cert});
  const auto r = s.Tells({"--tls-ca", cert, "submit", "--wait",
                          s.Write("t.yaml", "name: t\ngame: nav5x5\nalice:\n  steps: 2000\n")});
  EXPECT_EQ(r.code, 0) << r.out << r.err;
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM results"), std::vector<std::string>{"1"});
}

TEST(Service, TlsWithClientCertificates) {
  Stack s("mtls");
  const std::string d = s.dir() + "/";
  const std::string ext = s.Write("san.ext", "subjectAltName=IP:127.0.0.1,DNS:localhost\n");
  auto signed_by_ca = [&](const std::string& name, const std::string& cn, const std::string& extra) {
    return "openssl req -newkey rsa:2048 -nodes -subj /CN=" + cn + " -keyout " + d + name + ".key -out " + d +
           name + ".csr && openssl x509 -req -in " + d + name + ".csr -CA " + d + "ca.pem -CAkey " + d +
           "ca.key -CAcreateserial -days 1 " + extra + " -out " + d + name + ".pem";
  };
  const std::string gen =
      "(openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=tells-test-ca -keyout " + d +
      "ca.key -out " + d + "ca.pem && " + signed_by_ca("server", "localhost", "-extfile " + ext) + " && " +
      signed_by_ca("client", "tells-client", "") +
      " && openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=rogue -keyout " + d +
      "rogue.key -out " + d + "rogue.pem) >/dev/null 2>&1";
  if (std::system(gen.c_str()) != 0) GTEST_SKIP() << "openssl cannot make test certificates";
  s.StartCoordinator(
      {"--tls-cert", d + "server.pem", "--tls-key", d + "server.key", "--tls-client-ca", d + "ca.pem"});
  const std::vector<std::string> trust = {"--timeout", "5", "--tls-ca", d + "ca.pem"};
  auto with = [&](std::vector<std::string> a, const std::vector<std::string>& rest) {
    a.insert(a.end(), rest.begin(), rest.end());
    return a;
  };
  // Without a client certificate, or with one the CA did not sign, the handshake fails.
  EXPECT_EQ(s.Tells(with(trust, {"list"})).code, 1);
  EXPECT_EQ(s.Tells(with(trust, {"--tls-cert", d + "rogue.pem", "--tls-key", d + "rogue.key", "list"})).code,
            1);
  // Half a client identity is bad input, refused before any call.
  const auto half = s.Tells(with(trust, {"--tls-cert", d + "client.pem", "list"}));
  EXPECT_EQ(half.code, 2);
  EXPECT_NE(half.err.find("--tls-cert and --tls-key go together"), std::string::npos) << half.err;
  const auto missing =
      s.Tells(with(trust, {"--tls-cert", d + "nope.pem", "--tls-key", d + "client.key", "list"}));
  EXPECT_EQ(missing.code, 2);
  EXPECT_NE(missing.err.find("nope.pem: cannot open file"), std::string::npos) << missing.err;
  // With the CA's client certificate, the worker and the CLI get through.
  const std::vector<std::string> client = {"--tls-ca",       d + "ca.pem", "--tls-cert",
                                           d + "client.pem", "--tls-key",  d + "client.key"};
  s.StartWorker("mtls", 1, client);
  const auto r = s.Tells(with(
      client, {"submit", "--wait", s.Write("t.yaml", "name: t\ngame: nav5x5\nalice:\n  steps: 2000\n")}));
  EXPECT_EQ(r.code, 0) << r.out << r.err;
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM results"), std::vector<std::string>{"1"});
}

// The worker-facing CompleteBatch, called directly: each result is judged on its own,
// and the jobs asked for with the results are leased once they are recorded.
// Status and Results come in pages: a huge sweep fits in no single message (gRPC's 64 MB)
// and the coordinator builds one page at a time. A caller that does not page gets a whole
// small sweep, or a clear refusal for a big one; `tells` pages.
TEST(Service, StatusAndResultsComeInPages) {
  Stack s("pages");
  s.StartCoordinator();
  ASSERT_EQ(s.Tells({"submit",
                     s.Write("big.yaml", "name: big\ngame: nav5x5\nalice:\n  seeds: 10003\n  steps: 100\n")})
                .code,
            0);
  auto stub = v1::Tells::NewStub(grpc::CreateChannel(s.address(), grpc::InsecureChannelCredentials()));
  auto ctx = [] { return CallContext(std::chrono::seconds(30)); };
  v1::SweepPage page;
  page.set_name("big");
  page.set_max_jobs(4000);
  std::vector<int64_t> ids;
  for (int k = 0; k < 10; ++k) {
    v1::ResultsReply r;
    const grpc::Status st = stub->Results(ctx().get(), page, &r);
    ASSERT_TRUE(st.ok()) << st.error_message();
    for (const auto& j : r.jobs()) ids.push_back(j.id());
    EXPECT_EQ(r.more(), ids.size() < 10003u) << ids.size();
    if (!r.more()) break;
    EXPECT_EQ(r.jobs_size(), 4000);
    page.set_after_job(r.jobs(r.jobs_size() - 1).id());
  }
  ASSERT_EQ(ids.size(), 10003u);  // every job once, in order
  for (size_t k = 1; k < ids.size(); ++k) ASSERT_LT(ids[k - 1], ids[k]);

  // The largest pages allowed are cut at 3 MiB, so that a client with gRPC's default
  // 4 MiB limit (this one) can receive them; the pages still hold every job once.
  page.set_after_job(0);
  page.set_max_jobs(10000);
  std::vector<int64_t> again;
  int pages = 0;
  for (; pages < 10; ++pages) {
    v1::StatusReply r;
    const grpc::Status st = stub->Status(ctx().get(), page, &r);
    ASSERT_TRUE(st.ok()) << st.error_message();
    EXPECT_LE(r.ByteSizeLong(), (size_t{3} << 20) + 4096);  // 3 MiB and the job that crossed it
    for (const auto& j : r.jobs()) again.push_back(j.id());
    if (!r.more()) break;
    page.set_after_job(r.jobs(r.jobs_size() - 1).id());
  }
  EXPECT_GE(pages, 1);  // two pages at least: 10,000 jobs do not fit in 3 MiB
  EXPECT_EQ(again, ids);

  v1::SweepPage whole;  // not paging: too many for one reply
  whole.set_name("big");
  v1::StatusReply status;
  grpc::Status st = stub->Status(ctx().get(), whole, &status);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(st.error_message().find("has 10003 jobs"), std::string::npos) << st.error_message();
  ASSERT_EQ(s.Tells({"submit",
                     s.Write("wide.yaml", "name: wide\ngame: nav5x5\nalice:\n  seeds: 9000\n  steps: 100\n")})
                .code,
            0);
  whole.set_name("wide");  // few enough jobs, but too many bytes for one reply
  st = stub->Status(ctx().get(), whole, &status);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(st.error_message().find("MiB in one reply"), std::string::npos) << st.error_message();
  whole.set_name("big");
  for (const auto& [after, max, field] :
       {std::tuple{-1, 10, "after_job"}, std::tuple{0, 10001, "max_jobs"}, std::tuple{0, -5, "max_jobs"}}) {
    v1::SweepPage bad = whole;
    bad.set_after_job(after);
    bad.set_max_jobs(max);
    v1::ResultsReply r;
    st = stub->Results(ctx().get(), bad, &r);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << field;
    EXPECT_NE(st.error_message().find(field), std::string::npos) << st.error_message();
  }

  // The CLI gathers the pages: one row per job, the last one included.
  const auto r = s.Tells({"results", "big", "--group-by", "", "--format", "csv"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 10004) << r.out.substr(0, 300);
  EXPECT_NE(r.out.find("\n10003,alice,"), std::string::npos);
  const auto st2 = s.Tells({"status", "big"});
  EXPECT_EQ(st2.code, 0) << st2.err;

  // A small sweep still comes whole to a caller that does not page.
  ASSERT_EQ(s.Tells({"submit",
                     s.Write("small.yaml", "name: small\ngame: nav5x5\nalice:\n  seeds: 3\n  steps: 100\n")})
                .code,
            0);
  v1::SweepPage small;
  small.set_name("small");
  v1::ResultsReply all;
  ASSERT_TRUE(stub->Results(ctx().get(), small, &all).ok());
  EXPECT_EQ(all.jobs_size(), 3);
  EXPECT_FALSE(all.more());
}

// `tells local` gathers finished jobs' results while the sweep runs and fetches only the
// rest at its end: what it gathers must be exactly what one fetch at the end gives.
TEST(Service, ResultsGatheredWhileASweepRunsAreWhatOneFetchGives) {
  Stack s("follow");
  s.StartCoordinator();
  s.StartWorker("w1", 2);
  ASSERT_EQ(
      s.Tells({"submit", s.Write("f.yaml", "name: f\ngame: nav5x5\nalice:\n  seeds: 60\n  steps: 20000\n")})
          .code,
      0);
  ConnectionOptions co;
  co.coordinator = s.address();
  Connection c(co, grpc::InsecureChannelCredentials());
  ResultsFollower follower(c, 1);
  // Some of the results while it runs (all of them, on a machine fast enough).
  ASSERT_TRUE(WaitFor(
      [&] {
        EXPECT_TRUE(follower.CatchUp().ok());
        return follower.held() >= 10;
      },
      std::chrono::seconds(60)));
  const size_t held = follower.held();
  EXPECT_LE(held, 60u);
  v1::ResultsReply whole;
  ASSERT_TRUE(WaitFor(
      [&] {
        EXPECT_TRUE(FetchResults(c, "f", &whole).ok());
        return whole.sweep().state() == v1::SWEEP_STATE_DONE;
      },
      std::chrono::seconds(120)));
  std::vector<JobResult> gathered;
  ASSERT_TRUE(follower.Finish(&gathered).ok());
  const std::vector<JobResult> rows = BuildRows(whole);
  ASSERT_EQ(gathered.size(), 60u);
  ASSERT_EQ(rows.size(), 60u);
  for (size_t i = 0; i < 60; ++i) {
    EXPECT_EQ(gathered[i].fields.at("job"), std::to_string(i + 1));
    EXPECT_EQ(gathered[i].fields.at("state"), "done");
    EXPECT_EQ(gathered[i].metrics.size(), whole.jobs(static_cast<int>(i)).metrics().size());
    EXPECT_FALSE(gathered[i].metrics.empty());
    EXPECT_EQ(gathered[i].fields, rows[i].fields)
        << "job " << i + 1 << "; " << held << " were held before the end";
    EXPECT_EQ(gathered[i].metrics, rows[i].metrics) << "job " << i + 1;
  }
  EXPECT_EQ(follower.held(), 0u);  // handed over
}

TEST(Service, ABatchOfResultsIsRecordedResultByResultAndLeasesRideOnIt) {
  Stack s("batch");
  s.StartCoordinator();
  ASSERT_EQ(s.Tells({"submit", s.Write("three.yaml",
                                       "name: three\ngame: nav5x5\nalice:\n  seeds: 3\n  steps: "
                                       "200\n")})
                .code,
            0);
  auto stub = v1::Workers::NewStub(grpc::CreateChannel(s.address(), grpc::InsecureChannelCredentials()));
  auto ctx = [] { return CallContext(std::chrono::seconds(20)); };
  std::string me;
  const v1::LeaseReply leased = RegisterAndLease(stub.get(), "probe", 2, &me);
  ASSERT_EQ(leased.jobs_size(), 2);
  const v1::LeasedJob& a = leased.jobs(0);
  const v1::LeasedJob& b = leased.jobs(1);
  auto spec = ParseJobText(a.job_json(), "job", ".");
  ASSERT_TRUE(spec.ok()) << spec.status();
  const auto result = RunJob(*spec);
  ASSERT_TRUE(result.ok()) << result.status();

  v1::CompleteBatchRequest req;
  req.set_worker_id(me);
  req.set_lease_max_jobs(5);
  auto* good = req.add_results();
  good->set_job_id(a.job_id());
  good->set_lease_id(a.lease_id());
  good->set_key(a.key());
  *good->mutable_result() = *result;
  auto* damaged = req.add_results();
  damaged->set_job_id(b.job_id());
  damaged->set_lease_id(b.lease_id());
  damaged->set_key(b.key());
  // Another job's result under this one's key: refused alone.
  *damaged->mutable_result() = *result;
  v1::CompleteBatchReply reply;
  ASSERT_TRUE(stub->CompleteBatch(ctx().get(), req, &reply).ok());
  ASSERT_EQ(reply.outcomes_size(), 2);
  EXPECT_EQ(reply.outcomes(0).job_id(), a.job_id());
  EXPECT_EQ(reply.outcomes(0).code(), 0) << reply.outcomes(0).error();
  EXPECT_TRUE(reply.outcomes(0).accepted());
  EXPECT_EQ(reply.outcomes(1).code(), static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT));
  EXPECT_NE(reply.outcomes(1).error().find("result is for another key"), std::string::npos)
      << reply.outcomes(1).error();
  ASSERT_EQ(reply.jobs_size(), 1);  // the third job; the damaged one is still leased to us
  EXPECT_NE(reply.jobs(0).job_id(), a.job_id());
  EXPECT_NE(reply.jobs(0).job_id(), b.job_id());
  EXPECT_EQ(Query(s.db(), "SELECT id FROM jobs WHERE state = 4"),
            std::vector<std::string>{std::to_string(a.job_id())});
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM results"), std::vector<std::string>{"1"});

  // The same result again: acknowledged and dropped, recorded once.
  req.mutable_results()->DeleteSubrange(1, 1);
  req.set_lease_max_jobs(0);
  v1::CompleteBatchReply again;
  ASSERT_TRUE(stub->CompleteBatch(ctx().get(), req, &again).ok());
  ASSERT_EQ(again.outcomes_size(), 1);
  EXPECT_EQ(again.outcomes(0).code(), 0);
  EXPECT_FALSE(again.outcomes(0).accepted());
  EXPECT_EQ(again.jobs_size(), 0);
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM results"), std::vector<std::string>{"1"});

  // Malformed calls are refused as a whole.
  v1::CompleteBatchRequest empty;
  empty.set_worker_id(me);
  const grpc::Status none = stub->CompleteBatch(ctx().get(), empty, &again);
  EXPECT_EQ(none.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(none.error_message().find("results"), std::string::npos) << none.error_message();
  req.set_lease_max_jobs(65);
  const grpc::Status greedy = stub->CompleteBatch(ctx().get(), req, &again);
  EXPECT_EQ(greedy.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(greedy.error_message().find("lease_max_jobs"), std::string::npos) << greedy.error_message();
}

TEST(Service, AJobWhoseLeaseReplyWasLostIsRequeuedWithinHeartbeatsNotAtLeaseExpiry) {
  Stack s("lost-lease");
  s.StartCoordinator({"--lease-ms", "60000", "--heartbeat-ms", "200"});
  ASSERT_EQ(s.Tells({"submit", s.Write("one.yaml", "name: one\ngame: nav5x5\nalice:\n  steps: 200\n")}).code,
            0);
  // A worker whose lease reply never arrives: it is leased the job, but goes on
  // heartbeating that it holds nothing.
  auto stub = v1::Workers::NewStub(grpc::CreateChannel(s.address(), grpc::InsecureChannelCredentials()));
  auto ctx = [] { return CallContext(std::chrono::seconds(20)); };
  std::string me;
  ASSERT_EQ(RegisterAndLease(stub.get(), "lossy", 1, &me).jobs_size(), 1);
  s.StartWorker("real");
  const auto start = std::chrono::steady_clock::now();
  const bool done = WaitFor(
      [&] {
        v1::HeartbeatRequest beat;
        beat.set_worker_id(me);
        beat.set_holds_all(true);
        v1::HeartbeatReply reply;
        EXPECT_TRUE(stub->Heartbeat(ctx().get(), beat, &reply).ok());
        std::this_thread::sleep_for(std::chrono::milliseconds(200));
        return Query(s.db(), "SELECT state FROM jobs") == std::vector<std::string>{"4"};
      },
      std::chrono::seconds(30));
  ASSERT_TRUE(done) << Slurp(s.dir() + "/coordinator.log");
  // Two heartbeats of 200 ms and a 200-step job, not the 60 s lease.
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(10));
  const std::string log = Slurp(s.dir() + "/coordinator.log");
  EXPECT_NE(log.find("requeued: " + me + " does not hold it"), std::string::npos) << log;
  EXPECT_NE(log.find("done by real"), std::string::npos) << log;
}

// The result files in a worker's spool directory.
std::vector<std::filesystem::path> SpooledFiles(const std::string& spool) {
  std::vector<std::filesystem::path> files;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(spool, ec)) {
    if (e.path().extension() == ".pb") files.push_back(e.path());
  }
  return files;
}

// A coordinator with `flags` and a worker "w" run kLong until a Bob runs; then the
// coordinator is killed, and the worker spools what it finishes meanwhile. `*port` is the
// coordinator's, to restart it on. Call through ASSERT_NO_FATAL_FAILURE.
void LoseTheCoordinatorWhileABobRuns(Stack& s, const std::vector<std::string>& flags, int* port) {
  s.StartCoordinator(flags);
  *port = s.port();
  s.StartWorker("w");
  ASSERT_EQ(s.Tells({"submit", s.Write("long.yaml", kLong)}).code, 0);
  ASSERT_TRUE(
      WaitFor([&] { return !Query(s.db(), "SELECT id FROM jobs WHERE role = 'bob' AND state = 3").empty(); },
              std::chrono::seconds(30)));
  s.KillCoordinator(SIGKILL);
}

// Results stay in the worker's memory until recorded; one finished while the coordinator
// is down goes to the spool on disk, and from there to the restarted coordinator.
TEST(Service, AResultFinishedWhileTheCoordinatorIsAwayIsSpooledThenDelivered) {
  Stack s("away");
  const std::vector<std::string> flags = {"--lease-ms", "20000", "--heartbeat-ms", "300"};
  int port = 0;
  ASSERT_NO_FATAL_FAILURE(LoseTheCoordinatorWhileABobRuns(s, flags, &port));
  const std::string spool = s.dir() + "/spool-w";
  auto spooled = [&] { return SpooledFiles(spool).size(); };
  ASSERT_TRUE(WaitFor([&] { return spooled() > 0; }, std::chrono::seconds(20)))
      << "nothing spooled; worker log:\n"
      << Slurp(s.dir() + "/worker-w.log");
  s.StartCoordinator(flags, port);
  const auto watch = s.Tells({"watch", "long"});
  ASSERT_EQ(watch.code, 0) << watch.out << watch.err;
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM results"), std::vector<std::string>{"4"});
  EXPECT_TRUE(WaitFor([&] { return spooled() == 0; }, std::chrono::seconds(5)));
  EXPECT_EQ(Query(s.db(), "SELECT SUM(attempts) FROM jobs"), std::vector<std::string>{"0"});
}

// A stand-in for the coordinator's worker service, for tests of the worker against answers
// the real one would not give: it registers the worker with its own id and heartbeat
// interval (and a lease that never runs out); the test's class answers the rest.
class FakeCoordinator : public v1::Workers::Service {
 public:
  FakeCoordinator(std::string worker_id, int heartbeat_ms)
      : worker_id_(std::move(worker_id)), heartbeat_ms_(heartbeat_ms) {}
  grpc::Status Register(grpc::ServerContext*, const v1::RegisterRequest*, v1::RegisterReply* r) override {
    r->set_worker_id(worker_id_);
    r->set_heartbeat_ms(heartbeat_ms_);
    r->set_lease_ms(600000);
    return grpc::Status::OK;
  }

 protected:
  // A short Alice job (1,000 steps) as a lease of it, with its key.
  static void LeaseAlice(int64_t job_id, int64_t lease_id, int seed, v1::LeasedJob* l) {
    const json j = {{"role", "alice"}, {"game", "nav5x5"}, {"regularizer", "action"},
                    {"beta", 0.0},     {"seed", seed},     {"steps", 1000}};
    auto spec = ParseJob(j, "test", ".");
    l->set_job_id(job_id);
    l->set_lease_id(lease_id);
    l->set_job_json(j.dump());
    l->set_key(spec.ok() ? spec->key : "");
  }

 private:
  const std::string worker_id_;
  const int heartbeat_ms_;
};

// A fake coordinator served on a free loopback port, and a real tells-worker ("w", one
// slot, its log the stack's worker.log) started against it. The worker is started only
// once the fake listens (port != 0); its pid is -1 if it could not be started.
struct FakeAndWorker {
  std::unique_ptr<grpc::Server> server;
  int port = 0;
  pid_t worker = -1;
};
FakeAndWorker StartWorkerAgainst(FakeCoordinator* fake, const Stack& s, const std::string& spool) {
  FakeAndWorker f;
  grpc::ServerBuilder b;
  b.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &f.port);
  b.RegisterService(fake);
  f.server = b.BuildAndStart();
  if (f.port == 0) return f;
  f.worker = Spawn({TELLS_WORKER_BIN, "--coordinator", "127.0.0.1:" + std::to_string(f.port), "--slots", "1",
                    "--name", "w", "--spool", spool},
                   s.dir() + "/worker.log");
  return f;
}

// A coordinator that leases jobs one at a time and records none of their results, as one
// whose disk is full answers: RESOURCE_EXHAUSTED for each. It counts the results sent.
class RefusingCoordinator final : public FakeCoordinator {
 public:
  explicit RefusingCoordinator(int jobs) : FakeCoordinator("refused-1", 300), jobs_(jobs) {}
  grpc::Status Lease(grpc::ServerContext*, const v1::LeaseRequest*, v1::LeaseReply* r) override {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));  // a job every 100 ms or so
    const int id = ++leased_;
    if (id > jobs_) return grpc::Status::OK;
    LeaseAlice(id, id, id, r->add_jobs());
    return grpc::Status::OK;
  }
  grpc::Status Heartbeat(grpc::ServerContext*, const v1::HeartbeatRequest*, v1::HeartbeatReply*) override {
    return grpc::Status::OK;
  }
  grpc::Status CompleteBatch(grpc::ServerContext*, const v1::CompleteBatchRequest* req,
                             v1::CompleteBatchReply* r) override {
    sent_ += req->results_size();
    for (int i = 0; i < req->results_size(); ++i) {
      auto* o = r->add_outcomes();
      o->set_code(static_cast<int32_t>(grpc::StatusCode::RESOURCE_EXHAUSTED));
      o->set_error("sqlite: database or disk is full");
    }
    return grpc::Status::OK;
  }
  int sent() const { return sent_.load(); }

 private:
  const int jobs_;
  std::atomic<int> leased_{0};
  std::atomic<int> sent_{0};
};

// A worker whose results a reachable coordinator keeps refusing (full disk) keeps them all
// in its spool, but does not send the whole spool again with every new result: the
// passes over it slow down. Without that, n results cost ~n^2/2 sends.
TEST(Service, AWorkerWhoseResultsAreRefusedSlowsItsRetriesAndKeepsThemAll) {
  Stack s("refused");
  constexpr int kJobs = 40;
  RefusingCoordinator fake(kJobs);
  const std::string spool = s.dir() + "/spool";
  FakeAndWorker f = StartWorkerAgainst(&fake, s, spool);
  ASSERT_NE(f.port, 0);
  const pid_t w = f.worker;
  auto& server = f.server;
  auto spooled = [&] { return SpooledFiles(spool).size(); };
  const bool all = WaitFor([&] { return spooled() == size_t{kJobs}; }, std::chrono::seconds(60));
  std::this_thread::sleep_for(std::chrono::seconds(2));
  const int sent = fake.sent();
  kill(w, SIGKILL);
  waitpid(w, nullptr, 0);
  server->Shutdown();
  EXPECT_TRUE(all) << spooled() << " spooled; worker log:\n" << Slurp(s.dir() + "/worker.log");
  EXPECT_GE(sent, kJobs);              // each at least once
  EXPECT_LT(sent, 6 * kJobs) << sent;  // resending the spool with every result: ~kJobs^2/2 = 800
}

// A coordinator that leases job 1 to one worker twice: its first result (lease 1) is
// refused for a passing reason (a full disk) until `accept_first` is set, so the worker
// keeps it; lease 2 comes with that refusal, and its result is recorded. It keeps every
// heartbeat's list of jobs on their way.
class TwiceLeasingCoordinator final : public FakeCoordinator {
 public:
  using Clock = std::chrono::steady_clock;
  struct Beat {
    Clock::time_point at;
    bool lists_job_1 = false;
  };

  TwiceLeasingCoordinator() : FakeCoordinator("twice-1", 100) {}
  grpc::Status Lease(grpc::ServerContext*, const v1::LeaseRequest*, v1::LeaseReply* r) override {
    if (!leased_.exchange(true)) {
      LeaseAlice(1, 1, 1, r->add_jobs());
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(200));  // nothing more: a short long-poll
    }
    return grpc::Status::OK;
  }
  grpc::Status Heartbeat(grpc::ServerContext*, const v1::HeartbeatRequest* req,
                         v1::HeartbeatReply*) override {
    const bool listed =
        std::find(req->delivering().begin(), req->delivering().end(), 1) != req->delivering().end();
    std::lock_guard lock(mu_);
    beats_.push_back(Beat{Clock::now(), listed});
    return grpc::Status::OK;
  }
  grpc::Status CompleteBatch(grpc::ServerContext*, const v1::CompleteBatchRequest* req,
                             v1::CompleteBatchReply* r) override {
    for (const auto& result : req->results()) {
      auto* o = r->add_outcomes();
      o->set_job_id(result.job_id());
      if (result.lease_id() == 1 && !accept_first_.load()) {
        o->set_code(static_cast<int32_t>(grpc::StatusCode::RESOURCE_EXHAUSTED));
        o->set_error("sqlite: database or disk is full");
        if (!second_leased_.exchange(true))
          LeaseAlice(1, 2, 1, r->add_jobs());  // the job again, as after an expiry
        continue;
      }
      o->set_accepted(true);
      std::lock_guard lock(mu_);
      (result.lease_id() == 1 ? first_recorded_ : second_recorded_) = Clock::now();
    }
    return grpc::Status::OK;
  }

  void AcceptFirst() { accept_first_ = true; }
  std::optional<Clock::time_point> SecondRecorded() {
    std::lock_guard lock(mu_);
    return second_recorded_;
  }
  std::optional<Clock::time_point> FirstRecorded() {
    std::lock_guard lock(mu_);
    return first_recorded_;
  }
  std::vector<Beat> Beats() {
    std::lock_guard lock(mu_);
    return beats_;
  }

 private:
  std::atomic<bool> leased_{false};
  std::atomic<bool> second_leased_{false};
  std::atomic<bool> accept_first_{false};
  std::mutex mu_;
  std::vector<Beat> beats_;                           // guarded by mu_
  std::optional<Clock::time_point> first_recorded_;   // guarded by mu_
  std::optional<Clock::time_point> second_recorded_;  // guarded by mu_
};

// One job, two results on their way from one worker (run under two leases: the first
// kept after a refusal, the second recorded). The worker's heartbeats list the job as
// on its way until both are settled: the second one's record must not take the first
// one's entry with it (the coordinator would otherwise think the result lost and run the
// job a third time).
TEST(Service, AJobWithTwoResultsOnTheirWayStaysListedUntilBothAreRecorded) {
  Stack s("twice");
  TwiceLeasingCoordinator fake;
  FakeAndWorker f = StartWorkerAgainst(&fake, s, s.dir() + "/spool");
  ASSERT_NE(f.port, 0);
  const pid_t w = f.worker;
  auto& server = f.server;
  ASSERT_GT(w, 0);
  auto stop = [&] {
    kill(w, SIGKILL);
    waitpid(w, nullptr, 0);
    server->Shutdown();
  };
  if (!WaitFor([&] { return fake.SecondRecorded().has_value(); }, std::chrono::seconds(30))) {
    stop();
    FAIL() << "the second result never came; worker log:\n" << Slurp(s.dir() + "/worker.log");
  }
  // Heartbeats come every 100 ms: the ones a little after the second result was recorded
  // (and before the first is) must all list the job.
  const auto second = *fake.SecondRecorded();
  std::this_thread::sleep_for(std::chrono::milliseconds(1300));
  fake.AcceptFirst();
  const bool first = WaitFor([&] { return fake.FirstRecorded().has_value(); }, std::chrono::seconds(30));
  // Once both are recorded the job is no longer on its way.
  auto unlisted_since_both = [&] {
    const auto beats = fake.Beats();
    return !beats.empty() && beats.back().at > *fake.FirstRecorded() + std::chrono::milliseconds(300) &&
           !beats.back().lists_job_1;
  };
  const bool settled = first && WaitFor(unlisted_since_both, std::chrono::seconds(10));
  stop();
  int between = 0, listed = 0;
  for (const auto& beat : fake.Beats()) {
    if (beat.at < second + std::chrono::milliseconds(300) ||
        beat.at > second + std::chrono::milliseconds(1300)) {
      continue;
    }
    ++between;
    listed += beat.lists_job_1 ? 1 : 0;
  }
  EXPECT_GE(between, 3) << Slurp(s.dir() + "/worker.log");
  EXPECT_EQ(listed, between) << "heartbeats that left out the job still on its way: " << between - listed;
  EXPECT_TRUE(first) << "the kept result was never delivered again";
  EXPECT_TRUE(settled) << "the job stayed listed after both results were recorded";
}

// A spooled result that cannot be read back is dropped, and its job is no longer listed
// as on its way: the coordinator, back, runs it again within heartbeats instead of
// waiting for the lease (60 s here) to run out.
TEST(Service, AnUnreadableSpooledResultIsDroppedAndItsJobRunsAgainSoon) {
  Stack s("unreadable");
  const std::vector<std::string> flags = {"--lease-ms", "60000", "--heartbeat-ms", "300"};
  int port = 0;
  ASSERT_NO_FATAL_FAILURE(LoseTheCoordinatorWhileABobRuns(s, flags, &port));
  std::vector<std::filesystem::path> files;
  ASSERT_TRUE(WaitFor(
      [&] {
        files = SpooledFiles(s.dir() + "/spool-w");
        return !files.empty();
      },
      std::chrono::seconds(20)))
      << Slurp(s.dir() + "/worker-w.log");
  for (const auto& f : files) std::ofstream(f, std::ios::trunc) << "not a spooled result";
  const auto back = std::chrono::steady_clock::now();
  s.StartCoordinator(flags, port);
  const auto watch = s.Tells({"watch", "long"});
  ASSERT_EQ(watch.code, 0) << watch.out << watch.err;
  EXPECT_LT(std::chrono::steady_clock::now() - back, std::chrono::seconds(30))
      << Slurp(s.dir() + "/worker-w.log");
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM jobs WHERE state = 4"), std::vector<std::string>{"4"});
  EXPECT_NE(Slurp(s.dir() + "/worker-w.log").find("dropping unreadable spool file"), std::string::npos);
}

TEST(Service, SigtermedWorkerHandsItsJobBack) {
  Stack s("sigterm");
  // Expiry cannot explain a requeue: the lease is longer than the bounds below (which
  // leave room for a sanitizer build's slower training).
  s.StartCoordinator({"--lease-ms", "120000", "--heartbeat-ms", "300"});
  const pid_t w = s.StartWorker("leaving");
  ASSERT_EQ(s.Tells({"submit", s.Write("long.yaml", kLong)}).code, 0);
  ASSERT_TRUE(
      WaitFor([&] { return !Query(s.db(), "SELECT id FROM jobs WHERE role = 'bob' AND state = 3").empty(); },
              std::chrono::seconds(30)));
  const int status = s.KillWorker(w, SIGTERM);  // returns within seconds: it does not wait for the job
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  // Handed back: pending again at once, not counted as a failure.
  EXPECT_TRUE(WaitFor(
      [&] {
        return Query(s.db(), "SELECT COUNT(*) FROM jobs WHERE state = 3") == std::vector<std::string>{"0"};
      },
      std::chrono::seconds(2)));
  EXPECT_EQ(Query(s.db(), "SELECT SUM(attempts) FROM jobs"), std::vector<std::string>{"0"});
  // It told the coordinator first, so no job was leased to it while it left (such a job
  // would wait for its 120 s lease to expire).
  EXPECT_NE(Slurp(s.dir() + "/coordinator.log").find("worker leaving-1 is stopping"), std::string::npos);
  const auto t = std::chrono::steady_clock::now();
  s.StartWorker("next", 2);
  EXPECT_EQ(s.Tells({"watch", "long"}).code, 0);
  EXPECT_LT(std::chrono::steady_clock::now() - t, std::chrono::seconds(90));
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM jobs WHERE state = 4"), std::vector<std::string>{"4"});
}

// Workers that stopped or were lost are forgotten once not heard from for
// --forget-workers-after-s: `tells workers` no longer lists them, `--all` does, and a
// restarted coordinator does not bring them back.
TEST(Service, StoppedWorkersAreForgottenAndListedWithAll) {
  Stack s("forget");
  s.StartCoordinator({"--heartbeat-ms", "300", "--forget-workers-after-s", "1"});
  const pid_t stays = s.StartWorker("stays");
  const pid_t leaves = s.StartWorker("leaves");
  ASSERT_TRUE(WaitFor([&] { return s.Tells({"workers"}).out.find("leaves-") != std::string::npos; },
                      std::chrono::seconds(10)));
  const int status = s.KillWorker(leaves, SIGTERM);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  EXPECT_NE(s.Tells({"workers"}).out.find("gone"), std::string::npos);
  ASSERT_TRUE(WaitFor([&] { return s.Tells({"workers"}).out.find("leaves-") == std::string::npos; },
                      std::chrono::seconds(10)));
  const auto listed = s.Tells({"workers"});
  EXPECT_NE(listed.out.find("stays-"), std::string::npos) << listed.out;  // heard from all along
  const auto all = s.Tells({"workers", "--all"});
  ASSERT_EQ(all.code, 0) << all.err;
  EXPECT_NE(all.out.find("forgotten"), std::string::npos) << all.out;
  EXPECT_NE(all.out.find("leaves-"), std::string::npos) << all.out;
  EXPECT_NE(Slurp(s.dir() + "/coordinator.log").find("forgotten: not heard from for"), std::string::npos);
  s.KillWorker(stays, SIGTERM);
  s.KillCoordinator(SIGKILL);
  s.StartCoordinator({"--heartbeat-ms", "300"});
  EXPECT_EQ(s.Tells({"workers"}).out.find("leaves-"), std::string::npos);
  EXPECT_NE(s.Tells({"workers", "--all"}).out.find("leaves-"), std::string::npos);
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM workers WHERE forgotten_ms > 0"),
            std::vector<std::string>{"1"});
}

// --max-workers bounds the workers a coordinator tracks: one more registration is refused
// while every worker is alive, with a message naming the limit, and the coordinator stays
// up; once one has stopped, the next registration takes its place.
TEST(Service, RegistrationsBeyondMaxWorkersAreRefusedUntilOneStops) {
  Stack s("max-workers");
  s.StartCoordinator({"--max-workers", "1", "--heartbeat-ms", "250"});
  const pid_t one = s.StartWorker("one");
  ASSERT_TRUE(WaitFor([&] { return s.Tells({"workers"}).out.find("one-") != std::string::npos; },
                      std::chrono::seconds(10)));
  auto stub = v1::Workers::NewStub(grpc::CreateChannel(s.address(), grpc::InsecureChannelCredentials()));
  v1::RegisterRequest reg;
  reg.set_name("two");
  reg.set_slots(1);
  v1::RegisterReply reply;
  const grpc::Status refused = stub->Register(CallContext(std::chrono::seconds(20)).get(), reg, &reply);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(refused.error_message().find("--max-workers is 1"), std::string::npos) << refused.error_message();
  const auto listed = s.Tells({"workers"});
  ASSERT_EQ(listed.code, 0) << listed.err;
  EXPECT_EQ(listed.out.find("two-"), std::string::npos) << listed.out;
  const int status = s.KillWorker(one, SIGTERM);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  const grpc::Status taken = stub->Register(CallContext(std::chrono::seconds(20)).get(), reg, &reply);
  ASSERT_TRUE(taken.ok()) << taken.error_message();
  EXPECT_EQ(reply.worker_id().rfind("two-", 0), 0u) << reply.worker_id();
  EXPECT_NE(Slurp(s.dir() + "/coordinator.log").find("forgotten to make room (--max-workers)"),
            std::string::npos);
  const auto all = s.Tells({"workers", "--all"});
  EXPECT_NE(all.out.find("one-"), std::string::npos) << all.out;
  EXPECT_NE(all.out.find("forgotten"), std::string::npos) << all.out;
  // two never heartbeats: lost after three intervals, it makes room for three. `--all`
  // then lists the latest forgotten workers up to --limit, and says how many it left out.
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));  // > 3 x 250 ms
  reg.set_name("three");
  const grpc::Status third = stub->Register(CallContext(std::chrono::seconds(20)).get(), reg, &reply);
  ASSERT_TRUE(third.ok()) << third.error_message();
  const auto latest = s.Tells({"workers", "--all", "--limit", "1"});
  ASSERT_EQ(latest.code, 0) << latest.err;
  EXPECT_NE(latest.out.find("three-"), std::string::npos) << latest.out;
  EXPECT_NE(latest.out.find("two-"), std::string::npos) << latest.out;
  EXPECT_EQ(latest.out.find("one-"), std::string::npos) << latest.out;
  EXPECT_NE(latest.err.find("1 forgotten workers registered earlier are not listed"), std::string::npos)
      << latest.err;
  EXPECT_EQ(s.Tells({"workers", "--all", "--limit", "0"}).code, 2);  // out of range
}

// A watch asked for one update a minute still ends as soon as its sweep does, whether a
// client cancels it or its last job fails for good: both wake the coordinator's watches,
// which otherwise speak only at their interval.
TEST(Service, AWatchEndsAsSoonAsItsSweepIsCancelledOrFails) {
  Stack s("watch-end");
  s.StartCoordinator({"--max-attempts", "1"});
  ASSERT_EQ(s.Tells({"submit", s.Write("c.yaml", "name: c\ngame: nav5x5\nalice:\n  steps: 200\n")}).code, 0);
  ASSERT_EQ(s.Tells({"submit", s.Write("f.yaml", "name: f\ngame: nav5x5\nalice:\n  steps: 300\n")}).code, 0);
  auto channel = grpc::CreateChannel(s.address(), grpc::InsecureChannelCredentials());
  auto tells = v1::Tells::NewStub(channel);
  // Opens a watch on sweep `name` and reads its first update.
  struct Watch {
    std::unique_ptr<grpc::ClientContext> ctx = CallContext(std::chrono::seconds(20));
    std::unique_ptr<grpc::ClientReader<v1::SweepSummary>> reader;
    v1::SweepSummary first;
  };
  auto watch = [&](const std::string& name) {
    auto w = std::make_unique<Watch>();
    v1::WatchRequest req;
    req.mutable_sweep()->set_name(name);
    req.set_interval_ms(60000);
    w->reader = tells->Watch(w->ctx.get(), req);
    EXPECT_TRUE(w->reader->Read(&w->first));
    EXPECT_EQ(w->first.state(), v1::SWEEP_STATE_RUNNING);
    return w;
  };
  // Reads to the end of the stream: the last state it gave, and how long that took.
  auto last_state = [](Watch& w) {
    const auto t = std::chrono::steady_clock::now();
    v1::SweepSummary m = w.first;
    while (w.reader->Read(&m)) {
    }
    EXPECT_TRUE(w.reader->Finish().ok());
    return std::make_pair(m.state(), std::chrono::steady_clock::now() - t);
  };

  auto cancelled = watch("c");
  ASSERT_EQ(s.Tells({"cancel", "c"}).code, 0);
  const auto [c_state, c_took] = last_state(*cancelled);
  EXPECT_EQ(c_state, v1::SWEEP_STATE_CANCELLED);
  EXPECT_LT(c_took, std::chrono::seconds(10));

  // The one job of sweep f fails on its only attempt.
  auto failing = watch("f");
  auto workers = v1::Workers::NewStub(channel);
  std::string me;
  const v1::LeaseReply leased = RegisterAndLease(workers.get(), "failing", 1, &me);
  ASSERT_EQ(leased.jobs_size(), 1);
  v1::FailRequest fail;
  fail.set_worker_id(me);
  fail.set_job_id(leased.jobs(0).job_id());
  fail.set_lease_id(leased.jobs(0).lease_id());
  fail.set_error("test: the job broke");
  v1::FailReply failed;
  ASSERT_TRUE(workers->Fail(CallContext(std::chrono::seconds(20)).get(), fail, &failed).ok());
  const auto [f_state, f_took] = last_state(*failing);
  EXPECT_EQ(f_state, v1::SWEEP_STATE_FAILED);
  EXPECT_LT(f_took, std::chrono::seconds(10));
}

}  // namespace
}  // namespace tells::testing
