// The real service on loopback: coordinator, workers and CLI as separate processes;
// sweeps end to end, kills, tokens and TLS, paged replies, batched completions.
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
#include "tests/integration/service_helpers.h"
#include "worker/job/run.h"

namespace tells::testing {
namespace {

using json = nlohmann::json;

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
  EXPECT_NE(Slurp(s.dir() + "/coordinator.log").find("its lease to victim-1 expired without a heartbeat"),
            std::string::npos);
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
  // A worker without a token is told what gives it one (it has no --token flag).
  const pid_t tokenless = s.StartWorker("tokenless");
  EXPECT_TRUE(WaitFor(
      [&] { return Slurp(s.dir() + "/worker-tokenless.log").find("--auth-file") != std::string::npos; },
      std::chrono::seconds(10)))
      << Slurp(s.dir() + "/worker-tokenless.log");
  s.KillWorker(tokenless, SIGTERM);
  s.StartWorker("tok", 2, {"--auth-file", s.Write("worker-token.txt", "worker-token-456\n")});
  r = s.Tells({"submit", "--wait", good}, env);
  EXPECT_EQ(r.code, 0) << r.out << r.err;
}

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

// The worker-facing CompleteBatch, called directly: each result is judged on its own,
// and the jobs asked for with the results are leased once they are recorded.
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
  TestWorker me;
  const v1::LeaseReply leased = RegisterAndLease(stub.get(), "probe", 2, &me);
  ASSERT_EQ(leased.jobs_size(), 2);
  const v1::LeasedJob& a = leased.jobs(0);
  const v1::LeasedJob& b = leased.jobs(1);
  auto spec = ParseJobText(a.job_json(), "job", ".");
  ASSERT_TRUE(spec.ok()) << spec.status();
  const auto result = RunJob(*spec);
  ASSERT_TRUE(result.ok()) << result.status();

  v1::CompleteBatchRequest req;
  me.Name(&req);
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
  me.Name(&empty);
  const grpc::Status none = stub->CompleteBatch(ctx().get(), empty, &again);
  EXPECT_EQ(none.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(none.error_message().find("results"), std::string::npos) << none.error_message();
  req.set_lease_max_jobs(65);
  const grpc::Status greedy = stub->CompleteBatch(ctx().get(), req, &again);
  EXPECT_EQ(greedy.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(greedy.error_message().find("lease_max_jobs"), std::string::npos) << greedy.error_message();
}

}  // namespace
}  // namespace tells::testing
