#include "common/base/printable.h"

#include "common/base/strings.h"
#include "common/base/utf8.h"

namespace tells {
namespace {

bool NameChar(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' || c == '_' ||
         c == '-';
}

void AppendHexByte(unsigned char b, std::string* out) {
  static constexpr char kHex[] = "0123456789abcdef";
  out->append("\\x");
  out->push_back(kHex[b >> 4]);
  out->push_back(kHex[b & 0xf]);
}

// Calls `plain(ptr, len)` for each well-formed character that is not a control and
// `other(byte)` for each byte of one that is, or that is not UTF-8.
template <typename Plain, typename Other>
void Walk(std::string_view text, Plain plain, Other other) {
  const char* p = text.data();
  const char* const end = p + text.size();
  while (p < end) {
    const auto b = static_cast<unsigned char>(*p);
    if (b < 0x80) {
      if (b < 0x20 || b == 0x7f) {
        other(b);
      } else {
        plain(p, 1);
      }
      ++p;
      continue;
    }
    const char* tail = Utf8Tail(b, p + 1, end);
    // U+0080..U+009F (C2 80..C2 9F): the C1 controls, which some terminals obey.
    const bool c1 = tail != nullptr && b == 0xC2 && static_cast<unsigned char>(p[1]) < 0xA0;
    if (tail == nullptr || c1) {
      other(b);
      ++p;
      continue;
    }
    plain(p, static_cast<size_t>(tail - p));
    p = tail;
  }
}

}  // namespace

absl::Status CheckName(std::string_view name) {
  bool ok = !name.empty() && name.size() <= kMaxNameLength;
  for (char c : name) ok = ok && NameChar(c);
  if (ok) return absl::OkStatus();
  const std::string_view shown = name.substr(0, kMaxNameLength);
  return absl::InvalidArgumentError(Cat("'", Printable(shown), name.size() > shown.size() ? "..." : "",
                                        "' is not allowed: a name is ", kNameRule));
}

std::string Printable(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  Walk(
      text, [&](const char* p, size_t n) { out.append(p, n); },
      [&](unsigned char b) { AppendHexByte(b, &out); });
  return out;
}

std::string JsonStringBody(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  Walk(
      text,
      [&](const char* p, size_t n) {
        if (n == 1 && (*p == '"' || *p == '\\')) out.push_back('\\');
        out.append(p, n);
      },
      [&](unsigned char b) {
        if (b < 0x20 || b == 0x7f) {
          static constexpr char kHex[] = "0123456789abcdef";
          out.append("\\u00");
          out.push_back(kHex[b >> 4]);
          out.push_back(kHex[b & 0xf]);
        } else {
          out.append("\\ufffd");  // not UTF-8, or a C1 control's lead byte
        }
      });
  return out;
}

}  // namespace tells
