// UTF-8 checks for text that is stored and sent back (sweep files, names, map files).
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

namespace tells {

// The end of the continuation bytes of a well-formed UTF-8 sequence (Unicode's table 3-7:
// no overlong forms, no surrogates, nothing past U+10FFFF) whose lead byte, 0x80 or more,
// was `lead` and is just before `p`; nullptr if it is not one.
const char* Utf8Tail(unsigned char lead, const char* p, const char* end);
// The length of the longest prefix of `text` that is well-formed UTF-8: text.size() if
// all of it is.
size_t Utf8ValidPrefix(std::string_view text);
// "LINE:COL" (from 1) of byte `offset` of `text`.
std::string LineColumn(std::string_view text, size_t offset);

}  // namespace tells
