// The client's connection to a coordinator: address, token and TLS from flags or the
// environment (TELLS_COORDINATOR, TELLS_TOKEN), a deadline on every call.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "common/net/channel.h"
#include "tells/v1/tells.grpc.pb.h"

namespace tells {

struct ConnectionOptions {
  std::string coordinator = "127.0.0.1:7070";
  std::string token;
  TlsFiles tls;
  int timeout_s = 30;
};

class Connection {
 public:
  // `credentials` from MakeChannelCredentials(o.tls), built and checked once by the caller.
  Connection(const ConnectionOptions& o, const std::shared_ptr<grpc::ChannelCredentials>& credentials);
  // The same channel, calling with another token (the dashboard: each browser's own).
  Connection WithToken(const std::string& token) const;
  v1::Tells::Stub& stub() { return *stub_; }
  const std::string& token() const { return o_.token; }
  // A context with the deadline and the token.
  std::unique_ptr<grpc::ClientContext> Context(int timeout_s = 0) const;

 private:
  Connection(ConnectionOptions o, std::shared_ptr<grpc::Channel> channel);

  ConnectionOptions o_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Tells::Stub> stub_;
};

// Prints "tells: <what>: <message>" and returns the exit code for a failed call:
// 2 for bad input (INVALID_ARGUMENT), 1 otherwise.
int ReportError(const std::string& what, const grpc::Status& st);

}  // namespace tells
