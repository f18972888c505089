// Small string helpers. Debian's abseil is built with its own absl::string_view, which
// does not accept std::string_view, so the project uses these instead of absl/strings.
#pragma once

#include <sstream>
#include <string>
#include <string_view>
#include <vector>

namespace tells {

// Concatenates anything that can be written to a std::ostream.
template <class... Args>
std::string Cat(const Args&... args) {
  std::ostringstream os;
  (os << ... << args);
  return os.str();
}

// Splits on any of `delims`; with skip_empty, drops empty pieces.
std::vector<std::string_view> Split(std::string_view text, std::string_view delims, bool skip_empty);
std::string_view StripWhitespace(std::string_view s);
std::string Join(const std::vector<std::string>& parts, std::string_view sep);
// The end of the continuation bytes of a well-formed UTF-8 sequence (Unicode's table 3-7:
// no overlong forms, no surrogates, nothing past U+10FFFF) whose lead byte, 0x80 or more,
// was `lead` and is just before `p`; nullptr if it is not one.
inline const char* Utf8Tail(unsigned char lead, const char* p, const char* end) {
  int n = 0;
  unsigned char lo = 0x80, hi = 0xBF;  // the second byte's range; the others' is 80..BF
  if (lead >= 0xC2 && lead <= 0xDF) {
    n = 1;
  } else if (lead >= 0xE0 && lead <= 0xEF) {
    n = 2;
    if (lead == 0xE0) lo = 0xA0;
    if (lead == 0xED) hi = 0x9F;
  } else if (lead >= 0xF0 && lead <= 0xF4) {
    n = 3;
    if (lead == 0xF0) lo = 0x90;
    if (lead == 0xF4) hi = 0x8F;
  } else {
    return nullptr;
  }
  for (int i = 0; i < n; ++i, ++p) {
    if (p >= end) return nullptr;
    const auto b = static_cast<unsigned char>(*p);
    if (b < (i == 0 ? lo : 0x80) || b > (i == 0 ? hi : 0xBF)) return nullptr;
  }
  return p;
}
// The length of the longest prefix of `text` that is well-formed UTF-8: text.size() if
// all of it is.
size_t Utf8ValidPrefix(std::string_view text);
// "LINE:COL" (from 1) of byte `offset` of `text`.
std::string LineColumn(std::string_view text, size_t offset);
// Reads a whole file (binary); false if it cannot be opened.
bool ReadWholeFile(const std::string& path, std::string* out);

}  // namespace tells
