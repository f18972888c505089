// A real worker's results on their way: lost lease replies, a coordinator away, refusals,
// results sent twice, unreadable spool files; against the real coordinator or a fake one.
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

TEST(Service, AJobWhoseLeaseReplyWasLostIsRequeuedWithinHeartbeatsNotAtLeaseExpiry) {
  Stack s("lost-lease");
  s.StartCoordinator({"--lease-ms", "60000", "--heartbeat-ms", "200"});
  ASSERT_EQ(s.Tells({"submit", s.Write("one.yaml", "name: one\ngame: nav5x5\nalice:\n  steps: 200\n")}).code,
            0);
  // A worker whose lease reply never arrives: it is leased the job, but goes on
  // heartbeating that it holds nothing.
  auto stub = v1::Workers::NewStub(grpc::CreateChannel(s.address(), grpc::InsecureChannelCredentials()));
  auto ctx = [] { return CallContext(std::chrono::seconds(20)); };
  TestWorker me;
  ASSERT_EQ(RegisterAndLease(stub.get(), "lossy", 1, &me).jobs_size(), 1);
  s.StartWorker("real");
  const auto start = std::chrono::steady_clock::now();
  const bool done = WaitFor(
      [&] {
        v1::HeartbeatRequest beat;
        me.Name(&beat);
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
  EXPECT_NE(log.find("requeued: " + me.id + " does not hold it"), std::string::npos) << log;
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

}  // namespace
}  // namespace tells::testing
