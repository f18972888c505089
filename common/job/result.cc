#include "common/job/result.h"

#include "common/base/sha256.h"
#include "common/base/strings.h"

namespace tells {

std::string SignedResult(std::string_view body) {
  return Cat(body, kDigestMember, Sha256Hex(body, "}"), "\"}");
}

}  // namespace tells
