// What both gRPC services share: authorising a call, checking its fields, turning the
// scheduler's types into the protocol's, and absl::Status into grpc::Status.
#pragma once

#include <grpcpp/grpcpp.h>
#include <spdlog/spdlog.h>

#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "absl/status/statusor.h"
#include "common/base/strings.h"
#include "server/auth.h"
#include "server/scheduler.h"
#include "tells/v1/tells.pb.h"

namespace tells {

std::optional<std::string> BearerToken(const grpc::CallbackServerContext* ctx);
// OK if the call's token may make a call that needs `role`; `*caller` (if given) is who
// holds it.
grpc::Status Authorize(const Auth* auth, const grpc::CallbackServerContext* ctx, AuthRole role,
                       Caller* caller = nullptr);
// INVALID_ARGUMENT "FIELD: WHY".
grpc::Status Invalid(std::string_view field, std::string_view why);
// A worker's id as Register gives it (its name, at most 200 characters, and a number):
// anything else is refused before it is looked up or written to the log.
grpc::Status CheckWorkerId(const std::string& id);
// A status whose message fits in the trailers any client accepts (gRPC refuses received
// metadata past 8 KB by default, and the client then sees a transport error, not the
// message): messages quote what the caller sent, which can be far longer.
grpc::Status Bounded(const grpc::Status& st);
grpc::Status ToGrpc(const absl::Status& s);

v1::JobState ToProto(JobState s);
v1::SweepState ToProto(SweepState s);
v1::WorkerState ToProto(WorkerState s);
v1::Role ToProto(Role r);
void Fill(const SweepInfo& in, v1::SweepSummary* out);
// Takes the job's strings (a page of thousands is held only once, in the reply).
void Fill(JobInfo&& in, v1::JobSummary* out);
// Puts leased jobs into a reply, one log line each.
void AddLeases(const std::vector<Lease>& leases, const std::string& worker_id,
               google::protobuf::RepeatedPtrField<v1::LeasedJob>* out);

void Fill(const WorkerInfo& w, v1::WorkerInfo* out);

// The sweep a reference names (by id, or by name: the latest of that name).
absl::StatusOr<SweepInfo> Resolve(Scheduler* s, const v1::SweepRef& ref);
// A page of a sweep's jobs into a Status reply (without metrics) or a Results reply
// (with): at most 10,000 jobs and about 3 MiB of them, so that a reply fits a gRPC
// client's default limit (4 MiB) however large the jobs; `more` says the rest follows,
// after the last job sent.
grpc::Status Page(Scheduler* s, const v1::SweepPage& req, v1::StatusReply* reply);
grpc::Status Page(Scheduler* s, const v1::SweepPage& req, v1::ResultsReply* reply);

// A unary call answered at once: authorised, then `body` (an exception in it fails the
// call, not the coordinator), its status bounded.
// `body` takes the caller (auth.h) if it wants to know who made the call.
template <class F>
grpc::ServerUnaryReactor* Unary(grpc::CallbackServerContext* ctx, const Auth* auth, AuthRole role, F body) {
  auto* reactor = ctx->DefaultReactor();
  Caller caller;
  grpc::Status st = Authorize(auth, ctx, role, &caller);
  if (st.ok()) {
    try {
      if constexpr (std::is_invocable_v<F, const Caller&>) {
        st = body(caller);
      } else {
        st = body();
      }
    } catch (const std::exception& e) {
      spdlog::error("internal error: {}", e.what());
      st = grpc::Status(grpc::StatusCode::INTERNAL, Cat("internal error: ", e.what()));
    }
  }
  reactor->Finish(Bounded(st));
  return reactor;
}

}  // namespace tells
