// Workers coming and going, and watches ending: SIGTERM, stopped and forgotten workers,
// the limit on registrations, a cancelled or failed sweep.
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
  TestWorker me;
  const v1::LeaseReply leased = RegisterAndLease(workers.get(), "failing", 1, &me);
  ASSERT_EQ(leased.jobs_size(), 1);
  v1::FailRequest fail;
  me.Name(&fail);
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
