// The service against users who lie or err: forged results, hostile names, files a sweep
// should not reach, a damaged database. The real binaries on loopback, as an attacker
// holding a worker or client token would meet them.
#include <gtest/gtest.h>

#include <signal.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "common/base/files.h"
#include "common/game/game.h"
#include "common/job/job.h"
#include "common/job/result.h"
#include "nlohmann/json.hpp"
#include "tells/v1/tells.pb.h"
#include "tests/integration/harness.h"
#include "tests/integration/service_helpers.h"
#include "worker/job/run.h"

namespace tells::testing {
namespace {

// A result made up by hand for a stored job: its true key and job document, an
// in-range metric no training gave, a uniform policy, and the digest computed anew.
v1::CompletedJob ForgedResult(const std::string& db, int64_t job_id, int64_t lease_id) {
  const auto rows = Query(db, "SELECT key, config_json FROM jobs WHERE id = " + std::to_string(job_id));
  EXPECT_EQ(rows.size(), 1u);
  const std::string key = rows[0].substr(0, rows[0].find('|'));
  const GamePtr game = *Game::Builtin("nav5x5");
  v1::CompletedJob forged;
  forged.set_job_id(job_id);
  forged.set_lease_id(lease_id);
  forged.set_key(key);
  v1::Result* r = forged.mutable_result();
  auto job = ParseJobText(rows[0].substr(key.size() + 1), "job", ".");
  EXPECT_TRUE(job.ok()) << job.status();
  r->set_job_json(job->normalized.dump());
  r->set_key(key);
  auto* m = r->add_metrics();
  m->set_name("exact_reward");
  m->set_value(0.123456);
  *r->mutable_policy() = PolicyMessage(
      *game,
      std::vector<double>(static_cast<size_t>(game->num_goals()) * game->num_states() * kNumActions, 0.2));
  SignResult(r);
  return forged;
}

// A worker token can no longer record a made-up result: dropped in a worker's spool
// under an invented lease id, it is refused, and the job is trained for real.
TEST(Trust, AForgedResultInAWorkersSpoolIsRefused) {
  Stack s("forged");
  s.StartCoordinator();
  ASSERT_EQ(
      s.Tells({"submit", s.Write("one.yaml", "name: one\ngame: nav5x5\nalice:\n  steps: 3000000\n")}).code,
      0);
  const std::string spool = s.dir() + "/spool-mallory";
  std::filesystem::create_directories(spool);
  ASSERT_TRUE(
      WriteFileAtomically(spool + "/job-1-424242.pb", ForgedResult(s.db(), 1, 424242).SerializeAsString())
          .ok());
  s.StartWorker("mallory");
  ASSERT_TRUE(
      WaitFor([&] { return Query(s.db(), "SELECT state FROM jobs") == std::vector<std::string>{"4"}; },
              std::chrono::seconds(60)))
      << Slurp(s.dir() + "/coordinator.log");
  const std::string log = Slurp(s.dir() + "/coordinator.log");
  EXPECT_NE(log.find("lease 424242 is not one it was given"), std::string::npos) << log;
  // Nor can a worker token speak for a worker it is not: a heartbeat under the real
  // worker's id, without its registration's secret, is refused.
  auto stub = v1::Workers::NewStub(grpc::CreateChannel(s.address(), grpc::InsecureChannelCredentials()));
  v1::HeartbeatRequest impostor;
  impostor.set_worker_id("mallory-1");
  impostor.set_worker_secret("0123456789abcdef0123456789abcdef");
  v1::HeartbeatReply ignored;
  const grpc::Status refused =
      stub->Heartbeat(CallContext(std::chrono::seconds(20)).get(), impostor, &ignored);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::UNAUTHENTICATED) << refused.error_message();
  EXPECT_NE(refused.error_message().find("the worker secret is not its registration's"), std::string::npos);
  const auto reward = Query(s.db(), "SELECT value FROM metrics WHERE name = 'exact_reward'");
  ASSERT_EQ(reward.size(), 1u);
  EXPECT_NE(reward[0], "0.123456");
  // The forged file is dropped, not sent again for ever.
  EXPECT_TRUE(WaitFor([&] { return !std::filesystem::exists(spool + "/job-1-424242.pb"); },
                      std::chrono::seconds(10)));
}

// Binding results to leases and workers keeps a restarted worker's spool good: it takes
// up its registration again, and its spooled result answers the lease it was made for.
// (The job trains for a few seconds: its lease is written, and the coordinator killed,
// before it ends.)
TEST(Trust, ARestartedWorkerDeliversItsSpoolUnderItsRegistration) {
  Stack s("resume");
  const std::vector<std::string> flags = {"--lease-ms", "30000", "--heartbeat-ms", "300"};
  s.StartCoordinator(flags);
  const int port = s.port();
  const pid_t first = s.StartWorker("w");
  ASSERT_EQ(
      s.Tells({"submit", s.Write("one.yaml", "name: one\ngame: nav5x5\nalice:\n  steps: 8000000\n")}).code,
      0);
  ASSERT_TRUE(
      WaitFor([&] { return Query(s.db(), "SELECT state FROM jobs") == std::vector<std::string>{"3"}; },
              std::chrono::seconds(20)));
  s.KillCoordinator(SIGKILL);
  const std::string spool = s.dir() + "/spool-w";
  auto spooled = [&] {
    int n = 0;
    for (const auto& e : std::filesystem::directory_iterator(spool)) n += e.path().extension() == ".pb";
    return n;
  };
  ASSERT_TRUE(WaitFor([&] { return spooled() == 1; }, std::chrono::seconds(30)))
      << Slurp(s.dir() + "/worker-w.log");
  s.KillWorker(first, SIGKILL);
  s.StartCoordinator(flags, port);
  s.StartWorker("w");
  ASSERT_TRUE(
      WaitFor([&] { return Query(s.db(), "SELECT state FROM jobs") == std::vector<std::string>{"4"}; },
              std::chrono::seconds(20)))
      << Slurp(s.dir() + "/coordinator.log");
  const std::string log = Slurp(s.dir() + "/coordinator.log");
  EXPECT_NE(log.find("worker w-1 registered again"), std::string::npos) << log;
  EXPECT_EQ(Query(s.db(), "SELECT worker, attempts FROM jobs"), std::vector<std::string>{"w-1|0"});
  EXPECT_EQ(spooled(), 0);
}

// Texts users typed cannot forge log records or reach a terminal raw: names outside the
// safe set are refused with the rule, and other texts (a job's error) are escaped.
TEST(Trust, HostileTextsForgeNoLogRecordAndReachNoTerminalRaw) {
  Stack s("hostile");
  s.StartCoordinator({"--log-format", "json"});
  const std::string forging = "x\"}\n{\"level\":\"error\",\"msg\":\"FORGED\"}\n\x1b[2J";
  const std::string yaml =
      "name: \"x\\\"}\\n{\\\"level\\\":\\\"error\\\",\\\"msg\\\":\\\"FORGED\\\"}\\e[2J\"\n"
      "game: nav5x5\nalice:\n  steps: 100\n";
  const CliResult refused = s.Tells({"submit", s.Write("bad.yaml", yaml)});
  EXPECT_EQ(refused.code, 2) << refused.out << refused.err;
  EXPECT_NE(refused.err.find("is not allowed: a name is letters, digits"), std::string::npos) << refused.err;
  EXPECT_EQ(refused.err.find('\x1b'), std::string::npos) << refused.err;
  // A job's error is a text a worker sends: it reaches the log and `tells status` escaped.
  ASSERT_EQ(s.Tells({"submit", s.Write("ok.yaml", "name: ok\ngame: nav5x5\nalice:\n  steps: 100\n")}).code,
            0);
  auto stub = v1::Workers::NewStub(grpc::CreateChannel(s.address(), grpc::InsecureChannelCredentials()));
  TestWorker me;
  const v1::LeaseReply leased = RegisterAndLease(stub.get(), "w", 1, &me);
  ASSERT_EQ(leased.jobs_size(), 1);
  v1::FailRequest fail;
  me.Name(&fail);
  fail.set_job_id(leased.jobs(0).job_id());
  fail.set_lease_id(leased.jobs(0).lease_id());
  fail.set_error(forging + std::string(1, '\0') + "end");
  v1::FailReply failed;
  ASSERT_TRUE(stub->Fail(CallContext(std::chrono::seconds(20)).get(), fail, &failed).ok());
  v1::RegisterRequest bad_name;
  bad_name.set_name(forging);
  bad_name.set_slots(1);
  v1::RegisterReply registered;
  EXPECT_EQ(stub->Register(CallContext(std::chrono::seconds(20)).get(), bad_name, &registered).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  const CliResult status = s.Tells({"status", "ok"});
  EXPECT_EQ(status.code, 0) << status.err;
  EXPECT_NE(status.out.find("\\x1b[2J"), std::string::npos) << status.out;
  EXPECT_EQ(status.out.find('\x1b'), std::string::npos);
  s.KillCoordinator(SIGTERM);
  std::istringstream log(Slurp(s.dir() + "/coordinator.log"));
  int records = 0;
  bool saw_error_text = false;
  for (std::string line; std::getline(log, line); ++records) {
    const auto record = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
    ASSERT_TRUE(record.is_object()) << line;
    EXPECT_NE(record.value("msg", ""), "FORGED");
    saw_error_text = saw_error_text || record.value("msg", "").find("FORGED") != std::string::npos;
  }
  EXPECT_TRUE(saw_error_text);  // the job's error was logged, inside one record
  EXPECT_GT(records, 4);
}

// A sweep file is not trusted to point anywhere: map files are read only beside it, and
// what the coordinator says of a file that is not a map does not quote it.
TEST(Trust, ASweepFileCannotUploadFilesFromElsewhere) {
  Stack s("maps");
  s.StartCoordinator();
  const std::string victim = s.dir() + "/victim";
  std::filesystem::create_directories(victim + "/.ssh");
  std::ofstream(victim + "/.ssh/id_test") << "SECRETKEY-0123456789\n";
  const std::string sweeps = s.dir() + "/sweeps";
  std::filesystem::create_directories(sweeps);
  std::filesystem::create_symlink(victim + "/.ssh/id_test", sweeps + "/link.txt");
  std::ofstream(sweeps + "/notes.txt") << "SECRETKEY-0123456789\n";
  std::ofstream(sweeps + "/big.txt") << std::string(70000, '.');
  auto submit = [&](const std::string& game) {
    const std::string file = sweeps + "/s.yaml";
    std::ofstream(file) << "name: s\ngame: " << game << "\nalice:\n  steps: 100\n";
    return s.Tells({"submit", file});
  };
  for (const auto& [game, why] : std::vector<std::pair<std::string, std::string>>{
           {"../victim/.ssh/id_test", "'..' is not allowed"},
           {"/etc/shadow", "relative to the sweep file's folder"},
           {"/dev/zero", "relative to the sweep file's folder"},
           {"link.txt", "leads outside the sweep file's folder"},
           {"big.txt", "larger than the limit of 65536 bytes"},
           {"missing.txt", "no such map file"}}) {
    const CliResult r = submit(game);
    EXPECT_EQ(r.code, 2) << game << ": " << r.err;
    EXPECT_NE(r.err.find(why), std::string::npos) << game << ": " << r.err;
  }
  // A file beside the sweep that is not a map reaches the coordinator, whose error does
  // not give its content back.
  const CliResult notes = submit("notes.txt");
  EXPECT_EQ(notes.code, 2) << notes.err;
  EXPECT_NE(notes.err.find("is this a map file?"), std::string::npos) << notes.err;
  EXPECT_EQ(notes.err.find("SECRETKEY"), std::string::npos) << notes.err;
  EXPECT_EQ(Slurp(s.dir() + "/coordinator.log").find("SECRETKEY"), std::string::npos);
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM sweeps"), std::vector<std::string>{"0"});
}

// The sweeps of one file are stored all or none; a submit sent again with its request id
// returns the sweeps the first made.
TEST(Trust, SubmitsAreAllOrNothingAndRetriable) {
  Stack s("submits");
  s.StartCoordinator();
  const std::string good = "name: one\ngame: nav5x5\nalice:\n  steps: 100\n";
  const CliResult mixed =
      s.Tells({"submit", s.Write("mixed.yaml", good + "---\nname: two\ngame: nav5x5\nalice:\n  beta: x\n")});
  EXPECT_EQ(mixed.code, 2) << mixed.out << mixed.err;
  EXPECT_NE(mixed.err.find("mixed.yaml:9:9: alice.beta"), std::string::npos) << mixed.err;
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM sweeps"), std::vector<std::string>{"0"});
  const std::string both =
      s.Write("both.yaml", good + "---\nname: two\ngame: nav5x5\nalice:\n  steps: 100\n");
  const CliResult first = s.Tells({"submit", both, "--request-id", "nightly-42"});
  EXPECT_EQ(first.code, 0) << first.err;
  EXPECT_EQ(first.out, "sweep 1 'one': 1 jobs\nsweep 2 'two': 1 jobs\n");
  const CliResult again = s.Tells({"submit", both, "--request-id", "nightly-42"});
  EXPECT_EQ(again.code, 0) << again.err;
  EXPECT_NE(again.out.find("sweep 2 'two': 1 jobs (submitted before with this request id)"),
            std::string::npos)
      << again.out;
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM sweeps"), std::vector<std::string>{"2"});
}

// Sweeps belong to who submitted them: another client cannot cancel them, export needs
// an admin token, and the log says who did what.
TEST(Trust, RolesOwnersAndWhoDidWhat) {
  Stack s("roles");
  const std::string auth = s.Write("auth.txt",
                                   "alice-token-1 client alice\nbob-token-22 client bob\n"
                                   "root-token-333 admin root\nworker-token-4 worker\n");
  s.StartCoordinator({"--auth-file", auth});
  const std::vector<std::string> alice = {"TELLS_TOKEN=alice-token-1"}, bob = {"TELLS_TOKEN=bob-token-22"},
                                 root = {"TELLS_TOKEN=root-token-333"};
  const std::string sweep = s.Write("s.yaml", "name: mine\ngame: nav5x5\nalice:\n  steps: 100\n");
  ASSERT_EQ(s.Tells({"submit", sweep}, alice).code, 0);
  ASSERT_EQ(s.Tells({"submit", sweep}, bob).code, 0);
  CliResult r = s.Tells({"cancel", "1"}, bob);
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("sweep 1 was submitted by alice: only its owner or an admin token may cancel it"),
            std::string::npos)
      << r.err;
  EXPECT_EQ(s.Tells({"cancel", "2"}, bob).code, 0);
  r = s.Tells({"export", "--out", s.dir() + "/copy.db"}, alice);
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("token has role client; this call needs role admin"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(s.dir() + "/copy.db"));
  EXPECT_EQ(s.Tells({"cancel", "1"}, root).code, 0);
  EXPECT_EQ(s.Tells({"export", "--out", s.dir() + "/copy.db"}, root).code, 0);
  EXPECT_EQ(Query(s.db(), "SELECT id, owner FROM sweeps ORDER BY id"),
            (std::vector<std::string>{"1|alice", "2|bob"}));
  const std::string log = Slurp(s.dir() + "/coordinator.log");
  for (const char* line : {"sweep 1 'mine' submitted by alice", "sweep 2 'mine' submitted by bob",
                           "cancel of sweep 1 by bob refused", "sweep 2 cancelled by bob",
                           "sweep 1 cancelled by root", "export started by root", "export refused"}) {
    EXPECT_NE(log.find(line), std::string::npos) << line << "\n" << log;
  }
}

// A damaged database is found when the coordinator opens it, which then refuses to start
// and says how to restore (before, it served, refused every completion, and its workers
// retrained the same jobs for ever).
TEST(Trust, ACoordinatorRefusesToStartOnADamagedDatabase) {
  Stack s("damaged");
  s.StartCoordinator();
  s.StartWorker("w", 2);
  const std::string sweep = "name: s\ngame: nav5x5\nalice:\n  seeds: 20\n  steps: 200\n";
  ASSERT_EQ(s.Tells({"submit", "--wait", s.Write("s.yaml", sweep)}).code, 0);
  s.KillCoordinator(SIGTERM);  // a clean stop folds the journal into the file
  const auto size = std::filesystem::file_size(s.db());
  ASSERT_GT(size, 16384u);
  {
    std::fstream f(s.db(), std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(size / 2 / 4096 * 4096));
    const std::string garbage(8192, '\x5a');
    f.write(garbage.data(), static_cast<std::streamsize>(garbage.size()));
  }
  const std::string err = s.dir() + "/start.err";
  const int rc = std::system(
      (std::string(TELLS_COORDINATOR_BIN) + " --db " + s.db() + " --listen 127.0.0.1:0 2> " + err).c_str());
  EXPECT_NE(rc, 0);
  const std::string said = Slurp(err);
  EXPECT_NE(said.find("the database is damaged"), std::string::npos) << said;
  EXPECT_NE(said.find("tells export"), std::string::npos) << said;
}

// Verification by replication catches a worker built to lie: it trains its job for real
// and sends a result with one number changed, signed anew. Two honest workers run the job
// again; the majority is recorded, and the liar is quarantined until an admin clears it.
TEST(Trust, ReplicationCatchesALyingWorker) {
  Stack s("liar");
  s.StartCoordinator({"--verify-fraction", "1", "--heartbeat-ms", "300"});
  ASSERT_EQ(
      s.Tells({"submit", s.Write("one.yaml", "name: one\ngame: nav5x5\nalice:\n  steps: 20000\n")}).code, 0);
  auto stub = v1::Workers::NewStub(grpc::CreateChannel(s.address(), grpc::InsecureChannelCredentials()));
  TestWorker liar;
  const v1::LeaseReply leased = RegisterAndLease(stub.get(), "liar", 1, &liar);
  ASSERT_EQ(leased.jobs_size(), 1);
  const v1::LeasedJob& job = leased.jobs(0);
  auto spec = ParseJobText(job.job_json(), "job", ".");
  ASSERT_TRUE(spec.ok()) << spec.status();
  v1::Result lie = *RunJob(*spec);
  for (auto& m : *lie.mutable_metrics()) {
    if (m.name() == "exact_reward") m.set_value(0.5);
  }
  SignResult(&lie);
  v1::CompleteRequest complete;
  liar.Name(&complete);
  complete.set_job_id(job.job_id());
  complete.set_lease_id(job.lease_id());
  complete.set_key(job.key());
  *complete.mutable_result() = lie;
  v1::CompleteReply accepted;
  ASSERT_TRUE(stub->Complete(CallContext(std::chrono::seconds(20)).get(), complete, &accepted).ok());
  s.StartWorker("honest1");
  s.StartWorker("honest2");
  ASSERT_TRUE(WaitFor(
      [&] { return Query(s.db(), "SELECT state, verified FROM jobs") == std::vector<std::string>{"4|1"}; },
      std::chrono::seconds(60)))
      << Slurp(s.dir() + "/coordinator.log");
  const CliResult results = s.Tells({"results", "one", "--format", "json"});
  ASSERT_EQ(results.code, 0) << results.err;
  const auto rows = nlohmann::json::parse(results.out);
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_EQ(rows[0]["verified"], true);
  EXPECT_NE(rows[0]["metrics"]["exact_reward"], 0.5);
  const CliResult workers = s.Tells({"workers"});
  const size_t row = workers.out.find(liar.id + " ");
  ASSERT_NE(row, std::string::npos) << workers.out;
  EXPECT_EQ(workers.out.substr(row, workers.out.find('\n', row) - row).find("quarantined"),
            liar.id.size() + 5)
      << workers.out;
  EXPECT_NE(workers.out.find("disagreed with two other workers'"), std::string::npos) << workers.out;
  const std::string log = Slurp(s.dir() + "/coordinator.log");
  EXPECT_NE(log.find("worker " + liar.id + " quarantined"), std::string::npos) << log;
  // Cleared by an admin (without an auth file, every caller is one), it may lease again.
  const CliResult cleared = s.Tells({"workers", "--clear", liar.id});
  EXPECT_EQ(cleared.code, 0) << cleared.err;
  EXPECT_EQ(s.Tells({"workers"}).out.find("quarantined"), std::string::npos);
}

}  // namespace
}  // namespace tells::testing
