// The result document's canonical form, as the worker writes it and the coordinator
// checks it.
#pragma once

#include <string>
#include <string_view>

namespace tells {

// The document is compact and ends with kDigestMember, 64 hex digits and `"}` (then a
// newline): the canonical form, whose digest is that of the same bytes with the digest
// member cut out.
inline constexpr std::string_view kDigestMember = ",\"digest\":\"";
// The canonical form of a result whose compact JSON object, up to but without its closing
// brace, is `body`: body, kDigestMember, the SHA-256 of body and "}", and `"}` (no newline).
std::string SignedResult(std::string_view body);

}  // namespace tells
