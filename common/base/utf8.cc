#include "common/base/utf8.h"

#include <algorithm>

#include "common/base/strings.h"

namespace tells {

const char* Utf8Tail(unsigned char lead, const char* p, const char* end) {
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

size_t Utf8ValidPrefix(std::string_view text) {
  const char* p = text.data();
  const char* end = p + text.size();
  while (p < end) {
    const auto c = static_cast<unsigned char>(*p);
    const char* next = c < 0x80 ? p + 1 : Utf8Tail(c, p + 1, end);
    if (next == nullptr) break;
    p = next;
  }
  return static_cast<size_t>(p - text.data());
}

std::string LineColumn(std::string_view text, size_t offset) {
  const std::string_view before = text.substr(0, offset);
  const size_t line_start = before.rfind('\n');
  const size_t line = static_cast<size_t>(std::count(before.begin(), before.end(), '\n')) + 1;
  const size_t col = line_start == std::string_view::npos ? offset + 1 : offset - line_start;
  return Cat(line, ":", col);
}

}  // namespace tells
