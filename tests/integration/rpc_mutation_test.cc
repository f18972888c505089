// Every RPC of both services, called thousands of times by four callers at once with
// seeded random requests (every field filled from values at the edges: 0, -1, the integer
// limits, NaN, infinities, empty and 200 KB strings, unknown enum values, long repeated
// fields) and with the tokens of both roles, none or a wrong one; among them a worker
// driven by the test completes its real leases with damaged result documents. The real
// coordinator must answer every call with a status that names a client's mistake (never
// INTERNAL or UNKNOWN: those mean an exception or a bug), stay up, keep its database
// consistent, and run a sweep submitted afterwards to the end.
#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <future>
#include <iostream>
#include <limits>
#include <map>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "common/base/version.h"
#include "common/job/result.h"
#include "harness.h"
#include "nlohmann/json.hpp"
#include "tells/v1/tells.grpc.pb.h"
#include "tests/mutator.h"
#include "worker/job/run.h"

namespace tells::testing {
namespace {

using google::protobuf::FieldDescriptor;
using google::protobuf::Message;

constexpr const char* kClientToken = "client-token-1";
constexpr const char* kWorkerToken = "worker-token-2";

const char* kSweep = R"(name: fuzz
game: nav5x5
alice:
  beta: [0.025, -0.025]
  steps: 3000
bob:
  per_alice: 1
  steps: 3000
  eval_episodes: 100
)";

// Real values the random requests draw from as well, so that calls reach past "no such
// worker" and "no such job": ids and names that exist.
struct Pools {
  std::vector<std::string> strings;
  std::vector<int64_t> ids;
  std::vector<v1::Result> results;  // real results of leased jobs
};

class Filler {
 public:
  Filler(uint64_t seed, const Pools* pools) : rng_(seed), mutator_(seed), pools_(pools) {}

  size_t Below(size_t n) { return std::uniform_int_distribution<size_t>(0, n - 1)(rng_); }
  bool Chance(double p) { return std::uniform_real_distribution<double>(0, 1)(rng_) < p; }

  void Fill(Message* m, int depth = 0) {
    const auto* d = m->GetDescriptor();
    const auto* r = m->GetReflection();
    for (int i = 0; i < d->field_count(); ++i) {
      const FieldDescriptor* f = d->field(i);
      if (Chance(0.25)) continue;  // unset
      if (f->is_repeated()) {
        const size_t n = Chance(0.05) ? 300 : Below(4);
        for (size_t k = 0; k < n; ++k) Add(m, r, f, depth);
      } else {
        Set(m, r, f, depth);
      }
    }
  }

  // A damaged copy of a real result: its signed bytes damaged (the digest catches what
  // still parses), or its content damaged and signed again as a worker would (so that the
  // checks after the digest are reached).
  v1::Result DamagedResult() {
    v1::Result r = pools_->results[Below(pools_->results.size())];
    const bool resign = Chance(0.5);
    if (resign) r.clear_digest();
    v1::Result damaged;
    if (!damaged.ParseFromString(mutator_.Mutate(r.SerializeAsString()))) return r;
    if (resign) SignResult(&damaged);
    return damaged;
  }

 private:
  template <class T>
  T Pick(std::initializer_list<T> values) {
    return *(values.begin() + Below(values.size()));
  }

  int64_t Int() {
    if (!pools_->ids.empty() && Chance(0.5)) return pools_->ids[Below(pools_->ids.size())];
    return Pick<int64_t>({0, 1, -1, 2, 3, 64, 255, 256, 257, 10000, 10001,
                          std::numeric_limits<int32_t>::max(), std::numeric_limits<int32_t>::min(),
                          std::numeric_limits<int64_t>::max(), std::numeric_limits<int64_t>::min()});
  }

  double Double() {
    return Pick<double>({0.0, -0.0, 0.5, 1.0, 1.5, -1.0, std::nan(""),
                         std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
                         1e308, 5e-324});
  }

  std::string String(const FieldDescriptor* f) {
    const std::string& name = f->name();
    if (name == "sweep_yaml" && Chance(0.7)) {
      std::string yaml = kSweep;
      if (Chance(0.7)) yaml[Below(yaml.size())] = "0123456789:[]-, \n"[Below(17)];
      return yaml;
    }
    if (!pools_->strings.empty() && Chance(0.4)) return pools_->strings[Below(pools_->strings.size())];
    switch (Below(6)) {
      case 0:
        return "";
      case 1:
        return std::string(200 << 10, 'a');
      case 2:
        return "\xc3\xa9\xe2\x82\xac-\xf0\x9f\x98\x80";  // valid UTF-8 (proto3 strings must be)
      case 3:
        return "../../etc/passwd";
      case 4:
        return std::string(kTrainingVersion);
      default: {
        std::string s = "x";  // (not "x" + ...: GCC 12 warns falsely, -Wrestrict)
        s += std::to_string(Below(1000));
        return s;
      }
    }
  }

  void Set(Message* m, const google::protobuf::Reflection* r, const FieldDescriptor* f, int depth) {
    switch (f->cpp_type()) {
      case FieldDescriptor::CPPTYPE_INT32:
        r->SetInt32(m, f, static_cast<int32_t>(Int()));
        break;
      case FieldDescriptor::CPPTYPE_INT64:
        r->SetInt64(m, f, Int());
        break;
      case FieldDescriptor::CPPTYPE_UINT32:
        r->SetUInt32(m, f, static_cast<uint32_t>(Int()));
        break;
      case FieldDescriptor::CPPTYPE_UINT64:
        r->SetUInt64(m, f, static_cast<uint64_t>(Int()));
        break;
      case FieldDescriptor::CPPTYPE_DOUBLE:
        r->SetDouble(m, f, Double());
        break;
      case FieldDescriptor::CPPTYPE_FLOAT:
        r->SetFloat(m, f, static_cast<float>(Double()));
        break;
      case FieldDescriptor::CPPTYPE_BOOL:
        r->SetBool(m, f, Chance(0.5));
        break;
      case FieldDescriptor::CPPTYPE_ENUM:
        r->SetEnumValue(m, f, Pick<int>({-1, 0, 1, 2, 3, 4, 5, 6, 7, 1000}));
        break;
      case FieldDescriptor::CPPTYPE_STRING:
        r->SetString(m, f, String(f));
        break;
      case FieldDescriptor::CPPTYPE_MESSAGE:
        if (f->message_type() == v1::Result::descriptor() && !pools_->results.empty()) {
          r->MutableMessage(m, f)->CopyFrom(DamagedResult());
        } else if (depth < 4) {
          Fill(r->MutableMessage(m, f), depth + 1);
        }
        break;
    }
  }

  void Add(Message* m, const google::protobuf::Reflection* r, const FieldDescriptor* f, int depth) {
    switch (f->cpp_type()) {
      case FieldDescriptor::CPPTYPE_INT32:
        r->AddInt32(m, f, static_cast<int32_t>(Int()));
        break;
      case FieldDescriptor::CPPTYPE_INT64:
        r->AddInt64(m, f, Int());
        break;
      case FieldDescriptor::CPPTYPE_UINT32:
        r->AddUInt32(m, f, static_cast<uint32_t>(Int()));
        break;
      case FieldDescriptor::CPPTYPE_UINT64:
        r->AddUInt64(m, f, static_cast<uint64_t>(Int()));
        break;
      case FieldDescriptor::CPPTYPE_DOUBLE:
        r->AddDouble(m, f, Double());
        break;
      case FieldDescriptor::CPPTYPE_FLOAT:
        r->AddFloat(m, f, static_cast<float>(Double()));
        break;
      case FieldDescriptor::CPPTYPE_BOOL:
        r->AddBool(m, f, Chance(0.5));
        break;
      case FieldDescriptor::CPPTYPE_ENUM:
        r->AddEnumValue(m, f, Pick<int>({-1, 0, 1, 4, 1000}));
        break;
      case FieldDescriptor::CPPTYPE_STRING:
        r->AddString(m, f, String(f));
        break;
      case FieldDescriptor::CPPTYPE_MESSAGE:
        if (depth < 4) Fill(r->AddMessage(m, f), depth + 1);  // map entries too
        break;
    }
  }

  std::mt19937_64 rng_;
  Mutator mutator_;
  const Pools* pools_;
};

// The statuses a call may end with: each names what the caller did wrong, or that the
// call ran out of time (a long poll, a slow big submit).
bool Acceptable(grpc::StatusCode c) {
  return c != grpc::StatusCode::INTERNAL && c != grpc::StatusCode::UNKNOWN &&
         c != grpc::StatusCode::UNAVAILABLE && c != grpc::StatusCode::UNIMPLEMENTED;
}

std::unique_ptr<grpc::ClientContext> Context(const std::string& token, int timeout_ms) {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(timeout_ms));
  if (!token.empty()) ctx->AddMetadata("authorization", "Bearer " + token);
  return ctx;
}

grpc::Status CallUnary(grpc::GenericStub& stub, const std::string& method, const Message& request,
                       const std::string& token) {
  const std::string bytes = request.SerializeAsString();
  grpc::Slice slice(bytes);
  grpc::ByteBuffer req(&slice, 1), reply;
  auto ctx = Context(token, 1000);  // a long poll is cut short: DEADLINE_EXCEEDED is fine
  std::promise<grpc::Status> done;
  stub.UnaryCall(ctx.get(), method, grpc::StubOptions(), &req, &reply,
                 [&](const grpc::Status& st) { done.set_value(st); });
  return done.get_future().get();
}

TEST(RpcMutation, RandomRequestsToEveryCallAreAnsweredAndChangeNothingTheyShouldNot) {
  Stack s("rpc-mutation");
  const std::string auth =
      s.Write("auth.txt", std::string(kClientToken) + " client\n" + kWorkerToken + " worker\n");
  s.StartCoordinator({"--auth-file", auth, "--max-message-mb", "4", "--max-sweep-jobs", "2000"});
  const std::vector<std::string> env = {std::string("TELLS_TOKEN=") + kClientToken};
  ASSERT_EQ(s.Tells({"submit", s.Write("fuzz.yaml", kSweep)}, env).code, 0);

  auto channel = grpc::CreateChannel(s.address(), grpc::InsecureChannelCredentials());
  grpc::GenericStub generic(channel);
  auto workers = v1::Workers::NewStub(channel);
  auto tells = v1::Tells::NewStub(channel);

  // An error that quotes a huge argument still reaches the client as that error, cut
  // short, and not as a transport failure (its message travels in the trailers, which
  // clients accept up to 8 KB).
  {
    v1::SweepPage page;
    page.set_name(std::string(200 << 10, 'n'));
    v1::StatusReply reply;
    const grpc::Status st = tells->Status(Context(kClientToken, 5000).get(), page, &reply);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::NOT_FOUND) << st.error_message().substr(0, 200);
    EXPECT_LT(st.error_message().size(), 1100u);
    EXPECT_NE(st.error_message().find("no sweep named 'nnnn"), std::string::npos)
        << st.error_message().substr(0, 200);
  }

  // A worker driven by the test: registered, it leases real jobs and trains them, so that
  // damaged versions of their true results go out under true job and lease ids.
  Pools pools;
  v1::RegisterRequest reg;
  reg.set_name("fuzzer");
  reg.set_slots(2);
  reg.set_version(std::string(kTrainingVersion));
  v1::RegisterReply me;
  ASSERT_TRUE(workers->Register(Context(kWorkerToken, 5000).get(), reg, &me).ok());
  v1::LeaseRequest lease;
  lease.set_worker_id(me.worker_id());
  lease.set_worker_secret(me.worker_secret());
  lease.set_max_jobs(2);
  lease.set_wait_ms(2000);
  v1::LeaseReply leased;
  ASSERT_TRUE(workers->Lease(Context(kWorkerToken, 5000).get(), lease, &leased).ok());
  ASSERT_EQ(leased.jobs_size(), 2);
  for (const auto& j : leased.jobs()) {
    const AlicePolicy policy = PolicyOf(j.alice_policy());
    auto spec = ParseJobText(j.job_json(), "leased", ".", j.has_alice_policy() ? &policy : nullptr);
    ASSERT_TRUE(spec.ok()) << spec.status();
    auto result = RunJob(*spec);
    ASSERT_TRUE(result.ok()) << result.status();
    pools.results.push_back(*result);
    pools.ids.push_back(j.job_id());
    pools.ids.push_back(j.lease_id());
    pools.strings.push_back(j.key());
  }
  pools.strings.push_back(me.worker_id());
  pools.strings.push_back(me.worker_secret());
  pools.strings.push_back("fuzz");
  for (int64_t id = 1; id <= 5; ++id) pools.ids.push_back(id);

  const auto* pool = google::protobuf::DescriptorPool::generated_pool();
  std::vector<const google::protobuf::MethodDescriptor*> methods;
  for (const char* service : {"tells.v1.Tells", "tells.v1.Workers"}) {
    const auto* sd = pool->FindServiceByName(service);
    ASSERT_NE(sd, nullptr) << service;
    for (int i = 0; i < sd->method_count(); ++i) methods.push_back(sd->method(i));
  }
  ASSERT_EQ(methods.size(), 17u);

  // Four callers at once, as a coordinator serves them, each with its own seed and
  // share of the rounds. TELLS_MUTATION_ROUNDS and TELLS_MUTATION_SEED search longer or
  // elsewhere.
  const char* seed_env = std::getenv("TELLS_MUTATION_SEED");
  const uint64_t seed = seed_env != nullptr ? std::strtoull(seed_env, nullptr, 10) : 14;
  const int rounds = MutationRounds(2000);
  constexpr int kCallers = 4;
  std::vector<std::map<std::string, std::map<int, int>>> seen_by(kCallers);  // method -> code -> count
  auto caller = [&](int c) {
    Filler fill(seed * kCallers + c, &pools);
    auto& seen = seen_by[c];
    for (int i = c; i < rounds; i += kCallers) {
      // Cancel is among them: the sweep checked at the end is submitted afterwards.
      const auto* md = methods[fill.Below(methods.size())];
      std::unique_ptr<Message> request(
          google::protobuf::MessageFactory::generated_factory()->GetPrototype(md->input_type())->New());
      fill.Fill(request.get());
      const size_t t = fill.Below(20);
      const std::string token = t < 9 ? kWorkerToken : t < 18 ? kClientToken : t < 19 ? "" : "wrong-token";
      grpc::Status st;
      if (md->server_streaming()) {
        // A stream still open after a read or two is cancelled by the test; one the
        // coordinator ended has its own status.
        auto ctx = Context(token, 300);
        bool open = true;
        if (md->name() == "Watch") {
          auto reader = tells->Watch(ctx.get(), static_cast<const v1::WatchRequest&>(*request));
          v1::SweepSummary update;
          for (int k = 0; k < 2 && open; ++k) open = reader->Read(&update);
          if (open) ctx->TryCancel();
          st = reader->Finish();
        } else {
          auto reader = tells->Export(ctx.get(), static_cast<const v1::ExportRequest&>(*request));
          v1::ExportChunk chunk;
          open = reader->Read(&chunk);
          if (open) ctx->TryCancel();
          st = reader->Finish();
        }
        if (open && st.error_code() == grpc::StatusCode::CANCELLED) st = grpc::Status::OK;
      } else {
        st = CallUnary(generic, "/" + md->service()->full_name() + "/" + md->name(), *request, token);
      }
      ++seen[md->name()][st.error_code()];
      ASSERT_TRUE(Acceptable(st.error_code()))
          << "caller " << c << ", round " << i << ": " << md->full_name() << " -> " << st.error_code() << " "
          << st.error_message() << "\n"
          << request->ShortDebugString().substr(0, 2000);
    }
  };
  std::vector<std::thread> callers;
  for (int c = 0; c < kCallers; ++c) callers.emplace_back(caller, c);
  for (auto& t : callers) t.join();
  std::map<std::string, std::map<int, int>> seen;
  for (const auto& one : seen_by) {
    for (const auto& [method, codes] : one) {
      for (const auto& [code, n] : codes) seen[method][code] += n;
    }
  }
  ASSERT_EQ(seen.size(), methods.size());  // every call was made
  // The calls reached the coordinator's own checks, not only the transport's and the
  // token's: some were refused as bad arguments, and some passed.
  int ok = 0, invalid = 0;
  for (const auto& [method, codes] : seen) {
    ok += codes.contains(0) ? codes.at(0) : 0;
    invalid +=
        codes.contains(grpc::StatusCode::INVALID_ARGUMENT) ? codes.at(grpc::StatusCode::INVALID_ARGUMENT) : 0;
  }
  for (const auto& [method, codes] : seen) {  // what was reached, for the log
    std::cout << method << ":";
    for (const auto& [c, n] : codes) std::cout << " " << n << " x " << c;
    std::cout << "\n";
  }
  EXPECT_GT(ok, 50);
  EXPECT_GT(invalid, 50);

  // Still up and consistent; no handler threw (each would be logged as an internal error).
  EXPECT_EQ(s.Tells({"list"}, env).code, 0);
  EXPECT_EQ(Query(s.db(), "PRAGMA integrity_check"), std::vector<std::string>{"ok"});
  EXPECT_EQ(Query(s.db(), "PRAGMA foreign_key_check"), std::vector<std::string>{});
  EXPECT_EQ(Slurp(s.dir() + "/coordinator.log").find("internal error"), std::string::npos);

  // A sweep submitted now runs to the end on a real worker, and its results are the
  // ones a clean run gives (each job's result is its key's: the same bytes anywhere).
  s.StartWorker("real", 2, {"--auth-file", s.Write("worker-token.txt", std::string(kWorkerToken) + "\n")});
  // Other seeds: none of its jobs can reuse a result the fuzzer's worker got accepted.
  std::string after = kSweep;
  after.replace(after.find("name: fuzz"), 10, "name: after");
  after.replace(after.find("  steps: 3000\nbob"), 0, "  seeds: [7]\n");
  const auto r = s.Tells({"submit", "--wait", s.Write("after.yaml", after)}, env);
  ASSERT_EQ(r.code, 0) << r.out << r.err;
  const auto rows = Query(s.db(),
                          "SELECT COUNT(*) FROM jobs j JOIN sweeps w ON j.sweep_id = w.id "
                          "WHERE w.name = 'after' AND j.state = 4");
  EXPECT_EQ(rows, std::vector<std::string>{"4"});
  EXPECT_EQ(Query(s.db(), "PRAGMA integrity_check"), std::vector<std::string>{"ok"});
}

}  // namespace
}  // namespace tells::testing
