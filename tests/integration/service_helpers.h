// What the service tests share: raw calls to the coordinator and small sweeps.
#pragma once

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "tells/v1/tells.grpc.pb.h"
#include "tests/integration/harness.h"

namespace tells::testing {

// A context for a raw call to the coordinator, with a deadline.
inline std::unique_ptr<grpc::ClientContext> CallContext(std::chrono::seconds timeout) {
  auto c = std::make_unique<grpc::ClientContext>();
  c->set_deadline(std::chrono::system_clock::now() + timeout);
  return c;
}

// A worker's identity as its registration gave it, which names it in its requests.
struct TestWorker {
  std::string id;
  std::string secret;
  template <typename Request>
  void Name(Request* req) const {
    req->set_worker_id(id);
    req->set_worker_secret(secret);
  }
};

// A worker driven by the test itself: registered as `name`, then leased up to
// `max_jobs` jobs in one call. Returns the reply; `*me` is its identity.
inline v1::LeaseReply RegisterAndLease(v1::Workers::Stub* stub, const std::string& name, int max_jobs,
                                       TestWorker* me) {
  v1::RegisterRequest reg;
  reg.set_name(name);
  reg.set_slots(1);
  v1::RegisterReply registered;
  EXPECT_TRUE(stub->Register(CallContext(std::chrono::seconds(20)).get(), reg, &registered).ok());
  *me = TestWorker{registered.worker_id(), registered.worker_secret()};
  v1::LeaseRequest lease;
  me->Name(&lease);
  lease.set_max_jobs(max_jobs);
  lease.set_wait_ms(1000);
  v1::LeaseReply leased;
  EXPECT_TRUE(stub->Lease(CallContext(std::chrono::seconds(20)).get(), lease, &leased).ok());
  return leased;
}

inline const char* const kSmall = R"(name: small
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
inline const char* const kLong = R"(name: long
game: nav5x5
alice:
  beta: 0.025
  steps: 20000
bob:
  per_alice: 3
  steps: 250000
  eval_episodes: 1000
)";

inline std::vector<std::string> Digests(const std::string& db) {
  return Query(db, "SELECT key, digest FROM results ORDER BY key");
}

// Runs a sweep without faults on one worker and returns its result digests.
inline std::vector<std::string> Reference(const std::string& name, const char* sweep) {
  Stack ref(name + "-ref");
  ref.StartCoordinator();
  ref.StartWorker("ref", 2);
  const auto r = ref.Tells({"submit", "--wait", ref.Write("s.yaml", sweep)});
  EXPECT_EQ(r.code, 0) << r.out << r.err;
  return Digests(ref.db());
}

}  // namespace tells::testing
