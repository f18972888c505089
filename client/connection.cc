#include "client/connection.h"

#include <fstream>
#include <iostream>
#include <sstream>

#include "common/base/printable.h"
#include "common/base/strings.h"

namespace tells {

Connection::Connection(const ConnectionOptions& o,
                       const std::shared_ptr<grpc::ChannelCredentials>& credentials)
    : o_(o) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(256 << 20);
  args.SetMaxSendMessageSize(64 << 20);
  channel_ = grpc::CreateCustomChannel(o.coordinator, credentials, args);
  stub_ = v1::Tells::NewStub(channel_);
}

Connection::Connection(ConnectionOptions o, std::shared_ptr<grpc::Channel> channel)
    : o_(std::move(o)), channel_(std::move(channel)), stub_(v1::Tells::NewStub(channel_)) {}

Connection Connection::WithToken(const std::string& token) const {
  ConnectionOptions o = o_;
  o.token = token;
  return {std::move(o), channel_};
}

std::unique_ptr<grpc::ClientContext> Connection::Context(int timeout_s) const {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(std::chrono::system_clock::now() +
                    std::chrono::seconds(timeout_s > 0 ? timeout_s : o_.timeout_s));
  if (!o_.token.empty()) ctx->AddMetadata("authorization", "Bearer " + o_.token);
  return ctx;
}

int ReportError(const std::string& what, const grpc::Status& st) {
  std::string msg = Printable(st.error_message());  // it may quote what a user typed
  if (st.error_code() == grpc::StatusCode::UNAVAILABLE) {
    // What gRPC says of a plaintext call to a coordinator that serves TLS.
    const bool tls_hint = msg.find("Socket closed") != std::string::npos;
    msg = "coordinator unreachable (" + msg + ")" +
          (tls_hint ? "; a coordinator serving TLS closes plaintext connections: pass --tls-ca" : "");
  }
  if (st.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) msg = "no answer before the deadline";
  std::cerr << "tells: " << what << ": " << msg << "\n";
  return st.error_code() == grpc::StatusCode::INVALID_ARGUMENT ? 2 : 1;
}

}  // namespace tells
