// The two gRPC services (proto/tells/v1/tells.proto): Tells for clients and Workers for
// worker daemons. They only authorise, check fields and convert protos to the scheduler's
// types (rpc_util.h); calls that wait are parked with the hub (service_hub.h) and
// completions go through the group-commit writer (completion_writer.h).
//
// Every call is authorised first (auth.h), then validated (ids, sizes, enum values);
// a bad request gets INVALID_ARGUMENT with a message naming the field.
#pragma once

#include "server/auth.h"
#include "server/completion_writer.h"
#include "server/scheduler.h"
#include "server/service_hub.h"
#include "tells/v1/tells.grpc.pb.h"

namespace tells {

class TellsService final : public tells::v1::Tells::CallbackService {
 public:
  TellsService(Scheduler* scheduler, const Auth* auth, ServiceHub* hub)
      : scheduler_(scheduler), auth_(auth), hub_(hub) {}

  grpc::ServerUnaryReactor* Submit(grpc::CallbackServerContext* ctx, const v1::SubmitRequest* req,
                                   v1::SubmitReply* reply) override;
  grpc::ServerUnaryReactor* List(grpc::CallbackServerContext* ctx, const v1::ListRequest* req,
                                 v1::ListReply* reply) override;
  grpc::ServerUnaryReactor* Status(grpc::CallbackServerContext* ctx, const v1::SweepPage* req,
                                   v1::StatusReply* reply) override;
  grpc::ServerWriteReactor<v1::SweepSummary>* Watch(grpc::CallbackServerContext* ctx,
                                                    const v1::WatchRequest* req) override;
  grpc::ServerUnaryReactor* Cancel(grpc::CallbackServerContext* ctx, const v1::SweepRef* req,
                                   v1::CancelReply* reply) override;
  grpc::ServerUnaryReactor* Results(grpc::CallbackServerContext* ctx, const v1::SweepPage* req,
                                    v1::ResultsReply* reply) override;
  grpc::ServerUnaryReactor* Curves(grpc::CallbackServerContext* ctx, const v1::JobRef* req,
                                   v1::CurvesReply* reply) override;
  grpc::ServerUnaryReactor* Policy(grpc::CallbackServerContext* ctx, const v1::JobRef* req,
                                   v1::PolicyReply* reply) override;
  grpc::ServerUnaryReactor* Workers(grpc::CallbackServerContext* ctx, const v1::WorkersRequest* req,
                                    v1::WorkersReply* reply) override;
  grpc::ServerUnaryReactor* ClearQuarantine(grpc::CallbackServerContext* ctx, const v1::WorkerRef* req,
                                            v1::WorkerInfo* reply) override;
  grpc::ServerWriteReactor<v1::ExportChunk>* Export(grpc::CallbackServerContext* ctx,
                                                    const v1::ExportRequest* req) override;

 private:
  Scheduler* scheduler_;
  const Auth* auth_;
  ServiceHub* hub_;
};

class WorkerService final : public tells::v1::Workers::CallbackService {
 public:
  WorkerService(Scheduler* scheduler, const Auth* auth, ServiceHub* hub, CompletionWriter* writer)
      : scheduler_(scheduler), auth_(auth), hub_(hub), writer_(writer) {}

  grpc::ServerUnaryReactor* Register(grpc::CallbackServerContext* ctx, const v1::RegisterRequest* req,
                                     v1::RegisterReply* reply) override;
  grpc::ServerUnaryReactor* Lease(grpc::CallbackServerContext* ctx, const v1::LeaseRequest* req,
                                  v1::LeaseReply* reply) override;
  grpc::ServerUnaryReactor* Heartbeat(grpc::CallbackServerContext* ctx, const v1::HeartbeatRequest* req,
                                      v1::HeartbeatReply* reply) override;
  grpc::ServerUnaryReactor* Complete(grpc::CallbackServerContext* ctx, const v1::CompleteRequest* req,
                                     v1::CompleteReply* reply) override;
  grpc::ServerUnaryReactor* CompleteBatch(grpc::CallbackServerContext* ctx,
                                          const v1::CompleteBatchRequest* req,
                                          v1::CompleteBatchReply* reply) override;
  grpc::ServerUnaryReactor* Fail(grpc::CallbackServerContext* ctx, const v1::FailRequest* req,
                                 v1::FailReply* reply) override;

 private:
  // The caller is the worker it names: the id is well-formed and the secret is its
  // registration's. A worker the coordinator does not track gets `unknown` (what makes
  // that call's worker register again, or keep its results for later).
  grpc::Status Identify(const std::string& worker_id, const std::string& secret, grpc::StatusCode unknown);

  Scheduler* scheduler_;
  const Auth* auth_;
  ServiceHub* hub_;
  CompletionWriter* writer_;
};

}  // namespace tells
