// Unguessable values and their comparison: lease ids, worker secrets, tokens.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

namespace tells {

// A positive 63-bit integer from the operating system's random source (through OpenSSL).
int64_t RandomId();
// `bytes` random bytes as lower-case hex (2 * bytes characters).
std::string RandomHex(size_t bytes);
// Whether two texts are equal, in a time that depends on their lengths only: a
// comparison that stops at the first difference tells a guesser how much was right.
bool EqualInConstantTime(std::string_view a, std::string_view b);

}  // namespace tells
