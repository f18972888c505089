// SHA-256 (FIPS 180-4), for job keys, result digests and content-addressed policies.
#pragma once

#include <string>
#include <string_view>

namespace tells {

// Lower-case hex digest (64 characters) of `data`.
std::string Sha256Hex(std::string_view data);
// The same of `head` followed by `tail`, without joining them first.
std::string Sha256Hex(std::string_view head, std::string_view tail);

}  // namespace tells
