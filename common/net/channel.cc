#include "common/net/channel.h"

#include <openssl/bio.h>
#include <openssl/pem.h>
#include <openssl/x509.h>

#include <memory>

#include "common/base/files.h"
#include "common/base/strings.h"

namespace tells {
namespace {

// Whether a PEM private key belongs to the first certificate of a PEM chain. gRPC finds a
// mismatch only when it connects, and then says "empty address list".
bool KeyMatchesCertificate(const std::string& cert_pem, const std::string& key_pem) {
  std::unique_ptr<BIO, decltype(&BIO_free)> cert_bio(
      BIO_new_mem_buf(cert_pem.data(), static_cast<int>(cert_pem.size())), BIO_free);
  std::unique_ptr<BIO, decltype(&BIO_free)> key_bio(
      BIO_new_mem_buf(key_pem.data(), static_cast<int>(key_pem.size())), BIO_free);
  if (!cert_bio || !key_bio) return false;
  std::unique_ptr<X509, decltype(&X509_free)> cert(
      PEM_read_bio_X509(cert_bio.get(), nullptr, nullptr, nullptr), X509_free);
  std::unique_ptr<EVP_PKEY, decltype(&EVP_PKEY_free)> key(
      PEM_read_bio_PrivateKey(key_bio.get(), nullptr, nullptr, nullptr), EVP_PKEY_free);
  return cert && key && X509_check_private_key(cert.get(), key.get()) == 1;
}

}  // namespace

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
  if (!tls.cert.empty() && !KeyMatchesCertificate(ssl.pem_cert_chain, ssl.pem_private_key)) {
    return absl::InvalidArgumentError(
        Cat("--tls-key ", tls.key, " is not the private key of the certificate in --tls-cert ", tls.cert));
  }
  return grpc::SslCredentials(ssl);
}

}  // namespace tells
