#include "common/net/channel.h"

#include "common/base/files.h"
#include "common/base/strings.h"

namespace tells {

absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> MakeChannelCredentials(const TlsFiles& tls) {
  if (tls.ca.empty()) {
    if (!tls.cert.empty() || !tls.key.empty()) {
      return absl::InvalidArgumentError(
          "--tls-cert and --tls-key need --tls-ca (they are used with TLS only)");
    }
    return grpc::InsecureChannelCredentials();
  }
  if (tls.cert.empty() != tls.key.empty()) {
    return absl::InvalidArgumentError("--tls-cert and --tls-key go together");
  }
  grpc::SslCredentialsOptions ssl;
  const std::pair<const std::string*, std::string*> files[] = {
      {&tls.ca, &ssl.pem_root_certs}, {&tls.cert, &ssl.pem_cert_chain}, {&tls.key, &ssl.pem_private_key}};
  for (const auto& [path, out] : files) {
    if (path->empty()) continue;
    auto text = ReadFile(*path, 1 << 20);
    if (!text.ok()) return absl::InvalidArgumentError(text.status().message());
    *out = *std::move(text);
  }
  return grpc::SslCredentials(ssl);
}

}  // namespace tells
