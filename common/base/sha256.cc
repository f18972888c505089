#include "common/base/sha256.h"

#include <openssl/evp.h>

#include <memory>
#include <stdexcept>

namespace tells {

// OpenSSL's implementation: it uses the CPU's SHA extensions where present, which makes
// hashing a 30 KB result document ~10x cheaper than portable C (the coordinator hashes
// every result it records).
namespace {

std::string Hex(const unsigned char* md, unsigned int n) {
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out(64, '0');
  for (unsigned int i = 0; i < n; ++i) {
    out[2 * i] = kHex[md[i] >> 4];
    out[2 * i + 1] = kHex[md[i] & 0xf];
  }
  return out;
}

// The implementation, looked up once. OpenSSL 3 looks `EVP_sha256()` up among its
// providers again on every digest started with it (~1.5 us here: most of the cost of
// hashing a job's ~400-byte key, 1,000 of them in a submit); one fetched explicitly is
// used as it is. Kept for the life of the process.
const EVP_MD* Sha256() {
  static const EVP_MD* const md = [] {
    const EVP_MD* m = EVP_MD_fetch(nullptr, "SHA256", nullptr);
    return m != nullptr ? m : EVP_sha256();
  }();
  return md;
}

}  // namespace

std::string Sha256Hex(std::string_view data) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int n = 0;
  if (EVP_Digest(data.data(), data.size(), md, &n, Sha256(), nullptr) != 1 || n != 32) {
    throw std::runtime_error("sha256: OpenSSL EVP_Digest failed");
  }
  return Hex(md, n);
}

std::string Sha256Hex(std::string_view head, std::string_view tail) {
  std::unique_ptr<EVP_MD_CTX, void (*)(EVP_MD_CTX*)> ctx(EVP_MD_CTX_new(), EVP_MD_CTX_free);
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int n = 0;
  if (!ctx || EVP_DigestInit_ex(ctx.get(), Sha256(), nullptr) != 1 ||
      EVP_DigestUpdate(ctx.get(), head.data(), head.size()) != 1 ||
      EVP_DigestUpdate(ctx.get(), tail.data(), tail.size()) != 1 ||
      EVP_DigestFinal_ex(ctx.get(), md, &n) != 1 || n != 32) {
    throw std::runtime_error("sha256: OpenSSL digest failed");
  }
  return Hex(md, n);
}

}  // namespace tells
