// Channel credentials for the coordinator's clients (the CLI and workers): plaintext,
// TLS trusting a CA, or TLS with a client certificate as well (for a coordinator started
// with --tls-client-ca).
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "absl/status/statusor.h"

namespace tells {

struct TlsFiles {
  std::string ca;    // PEM: use TLS and trust this CA; empty for plaintext
  std::string cert;  // PEM: this side's certificate chain (with key), optional
  std::string key;   // PEM: its private key
};

// Errors name the file that cannot be read, or the flag that is missing.
absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> MakeChannelCredentials(const TlsFiles& tls);

}  // namespace tells
