#include "server/result_doc.h"

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <functional>
#include <optional>
#include <utility>
#include <vector>

#include "common/base/sha256.h"
#include "common/base/strings.h"
#include "common/base/utf8.h"
#include "common/job/job.h"
#include "common/job/result.h"
#include "nlohmann/json.hpp"

namespace tells {
namespace {

using ojson = nlohmann::ordered_json;
using Member = std::pair<std::string_view, std::string_view>;  // raw name (no quotes), raw value

constexpr int kMaxDepth = 64;

bool IsDigit(char c) { return c >= '0' && c <= '9'; }
bool IsHex(char c) { return IsDigit(c) || (c >= 'a' && c <= 'f') || (c >= 'A' && c <= 'F'); }

// A validating JSON scanner that moves over values without building anything. Each
// step takes the position to read from and returns the one after what it read, or
// nullptr if that is not valid JSON.
class Scanner {
 public:
  explicit Scanner(std::string_view s) : p_(s.data()), end_(s.data() + s.size()) {}

  bool AtEnd() const { return p_ == end_; }
  void SkipSpace() { p_ = Space(p_, end_); }
  bool Value(int depth) { return Advance(ValueAt(p_, end_, depth)); }
  // An object; with `members`, its members' raw names and values in order. With `until`,
  // the scan ends after the first member of that name (the rest is not read).
  bool Object(int depth, std::vector<Member>* members, std::string_view until = {}) {
    return Advance(ObjectAt(p_, end_, depth, members, until));
  }

 private:
  bool Advance(const char* p) {
    if (p == nullptr) return false;
    p_ = p;
    return true;
  }

  static const char* Space(const char* p, const char* end) {
    while (p < end && (*p == ' ' || *p == '\n' || *p == '\r' || *p == '\t')) ++p;
    return p;
  }

  static const char* ValueAt(const char* p, const char* end, int depth) {
    if (p >= end || depth > kMaxDepth) return nullptr;
    switch (*p) {
      case '{':
        return ObjectAt(p, end, depth, nullptr);
      case '[':
        return ArrayAt(p, end, depth);
      case '"':
        return StringAt(p, end);
      case 't':
        return WordAt(p, end, "true");
      case 'f':
        return WordAt(p, end, "false");
      case 'n':
        return WordAt(p, end, "null");
      default:
        return NumberAt(p, end);
    }
  }

  static const char* ObjectAt(const char* p, const char* end, int depth, std::vector<Member>* members,
                              std::string_view until = {}) {
    if (p >= end || *p != '{') return nullptr;
    p = Space(p + 1, end);
    if (p < end && *p == '}') return p + 1;
    while (true) {
      p = Space(p, end);
      const char* name = p;
      p = StringAt(p, end);
      if (p == nullptr) return nullptr;
      const std::string_view raw_name(name + 1, p - name - 2);
      p = Space(p, end);
      if (p >= end || *p != ':') return nullptr;
      p = Space(p + 1, end);
      const char* value = p;
      p = ValueAt(p, end, depth + 1);
      if (p == nullptr) return nullptr;
      if (members != nullptr) members->emplace_back(raw_name, std::string_view(value, p - value));
      if (!until.empty() && raw_name == until) return p;
      p = Space(p, end);
      if (p >= end) return nullptr;
      if (*p == '}') return p + 1;
      if (*p != ',') return nullptr;
      ++p;
    }
  }

  static const char* ArrayAt(const char* p, const char* end, int depth) {
    p = Space(p + 1, end);  // past the '['
    if (p < end && *p == ']') return p + 1;
    // Most of a result's bytes are arrays of numbers written without spaces: a number
    // followed at once by a comma is read straight on, without the general steps.
    const bool numbers = depth + 1 <= kMaxDepth;
    while (true) {
      p = Space(p, end);
      if (numbers && p < end && (IsDigit(*p) || *p == '-')) {
        p = NumberAt(p, end);
        if (p != nullptr && p < end && *p == ',') {
          ++p;
          continue;
        }
      } else {
        p = ValueAt(p, end, depth + 1);
      }
      if (p == nullptr) return nullptr;
      p = Space(p, end);
      if (p >= end) return nullptr;
      if (*p == ']') return p + 1;
      if (*p != ',') return nullptr;
      ++p;
    }
  }

  static const char* StringAt(const char* p, const char* end) {
    if (p >= end || *p != '"') return nullptr;
    ++p;
    while (p < end) {
      const auto c = static_cast<unsigned char>(*p++);
      if (c == '"') return p;
      if (c < 0x20) return nullptr;
      if (c == '\\') {
        if (p >= end) return nullptr;
        const char e = *p++;
        if (e == 'u') {
          // A UTF-16 surrogate is only half a character: a high one must be followed by
          // a low one, and a low one alone is refused (as the JSON parser does).
          const int unit = Hex4(p, end);
          if (unit < 0 || (unit >= 0xDC00 && unit <= 0xDFFF)) return nullptr;
          p += 4;
          if (unit >= 0xD800 && unit <= 0xDBFF) {
            if (end - p < 2 || p[0] != '\\' || p[1] != 'u') return nullptr;
            const int low = Hex4(p + 2, end);
            if (low < 0xDC00 || low > 0xDFFF) return nullptr;
            p += 6;
          }
        } else if (e != '"' && e != '\\' && e != '/' && e != 'b' && e != 'f' && e != 'n' && e != 'r' &&
                   e != 't') {
          return nullptr;
        }
      } else if (c >= 0x80) {  // well-formed UTF-8 only, as the JSON parser that reads it later insists
        p = Utf8Tail(c, p, end);
        if (p == nullptr) return nullptr;
      }
    }
    return nullptr;
  }

  // The four hex digits of a \u escape at `p`, or -1.
  static int Hex4(const char* p, const char* end) {
    if (end - p < 4) return -1;
    int v = 0;
    for (int i = 0; i < 4; ++i) {
      const char h = p[i];
      if (!IsHex(h)) return -1;
      v = v * 16 + (IsDigit(h) ? h - '0' : (h | 0x20) - 'a' + 10);
    }
    return v;
  }

  // One or more digits.
  static const char* DigitsAt(const char* p, const char* end) {
    if (p >= end || !IsDigit(*p)) return nullptr;
    do {
      ++p;
    } while (p < end && IsDigit(*p));
    return p;
  }

  // A number. One past a double's range (~1.8e308) is refused, as the JSON parser refuses
  // it; only a number with more than 300 whole digits (read again, as kLong) or with an
  // exponent (ExponentAt) can be, so the common ones pay nothing for the check.
  template <bool kLong = false>
  static const char* NumberAt(const char* p, const char* end) {
    const char* start = p;
    if (p < end && *p == '-') ++p;
    if (p < end && *p == '0') {
      ++p;
      if (p < end && IsDigit(*p)) return nullptr;  // no leading zeros
    } else {
      const char* digits = p;
      p = DigitsAt(p, end);
      if (p == nullptr) return nullptr;
      if constexpr (!kLong) {
        if (p - digits > 300) return LongNumberAt(start, end);
      }
    }
    if (p < end && *p == '.') {
      p = DigitsAt(p + 1, end);
      if (p == nullptr) return nullptr;
    }
    if (p < end && (*p == 'e' || *p == 'E')) return ExponentAt(start, p + 1, end);
    if constexpr (kLong) {
      if (!Finite(start, p)) return nullptr;
    }
    return p;
  }

  // Out of line, as ExponentAt and Finite are: inlined, they made the common path ~30%
  // slower (doc_bench, alternating runs).
  [[gnu::noinline]] static const char* LongNumberAt(const char* p, const char* end) {
    return NumberAt<true>(p, end);
  }

  // The exponent of the number at `start`, from just after its 'e', and the same check:
  // the number is below 10^(its whole digits + its exponent), and only one that might be
  // past a double's range is converted to be sure.
  [[gnu::noinline]] static const char* ExponentAt(const char* start, const char* p, const char* end) {
    const bool negative = p < end && *p == '-';
    if (p < end && (*p == '+' || *p == '-')) ++p;
    const char* digits = p;
    p = DigitsAt(p, end);
    if (p == nullptr) return nullptr;
    int64_t e = 0;
    for (const char* d = digits; d < p && e < 1000000; ++d) e = e * 10 + (*d - '0');  // saturates
    const char* w = start + (*start == '-');
    int64_t whole = 0;
    while (IsDigit(*w)) ++w, ++whole;  // the digits before the point (the exponent's 'e' ends them)
    if (whole + (negative ? -e : e) > 300 && !Finite(start, p)) return nullptr;
    return p;
  }

  // Whether the number text [p, end) is within the range of a double (strtod reads it as
  // JSON writes it: the programs never leave the C locale).
  [[gnu::cold, gnu::noinline]] static bool Finite(const char* p, const char* end) {
    const std::string text(p, end);
    return std::isfinite(std::strtod(text.c_str(), nullptr));
  }

  static const char* WordAt(const char* p, const char* end, std::string_view w) {
    if (static_cast<size_t>(end - p) < w.size() || std::string_view(p, w.size()) != w) return nullptr;
    return p + w.size();
  }

  const char* p_;
  const char* end_;
};

// The members of a JSON object that is the whole of `text`, or nullopt if it is not one.
std::optional<std::vector<Member>> Members(std::string_view text) {
  Scanner s(text);
  std::vector<Member> members;
  s.SkipSpace();
  if (!s.Object(0, &members)) return std::nullopt;
  s.SkipSpace();
  if (!s.AtEnd()) return std::nullopt;
  return members;
}

// The raw value of the first member called `name` of the JSON object `text`, reading no
// further than that member; nullopt if there is none (or what was read is not JSON).
std::optional<std::string_view> FirstMember(std::string_view text, std::string_view name) {
  Scanner s(text);
  std::vector<Member> members;
  s.SkipSpace();
  if (!s.Object(0, &members, name) || members.empty() || members.back().first != name) return std::nullopt;
  return members.back().second;
}

absl::Status NotAResult(std::string_view why) {
  return absl::InvalidArgumentError(std::string("result is not a result document: ") + std::string(why));
}

// The parts of a result document from the members of its canonical bytes without the
// digest member (already checked against `digest`). Both readers end here, so they give
// the same parts by construction.
absl::StatusOr<ResultParts> PartsOf(const std::vector<Member>& members, std::string_view digest) {
  ResultParts out;
  out.digest = std::string(digest);
  out.curves_json = "{}";
  bool has_key = false, has_metrics = false, has_curves = false, has_policy = false;
  for (const auto& [name, value] : members) {
    bool* seen = name == "key"       ? &has_key
                 : name == "metrics" ? &has_metrics
                 : name == "curves"  ? &has_curves
                 : name == "policy"  ? &has_policy
                                     : nullptr;
    if (seen == nullptr) continue;
    if (*seen) return NotAResult("duplicate member " + std::string(name));
    *seen = true;
    if (name == "key") {
      const ojson k = ojson::parse(value, nullptr, false);
      if (!k.is_string()) return NotAResult("key is not a string");
      out.key = k.get<std::string>();
    } else if (name == "metrics") {
      // The few numbers of a small object; non-numbers are ignored, as ever.
      const ojson m = ojson::parse(value, nullptr, false);
      if (!m.is_object()) return NotAResult("metrics is not an object");
      for (const auto& [metric, v] : m.items()) {
        if (v.is_number()) out.metrics[metric] = v.get<double>();
      }
    } else if (name == "curves") {
      if (value.front() != '{') return NotAResult("curves is not an object");
      out.curves_json = std::string(value);
    } else {
      // The text was read whole already (both paths): only its members up to the digest
      // are looked at again, which come before the big table.
      if (value.front() != '{') return NotAResult("policy is not an object");
      if (auto d = FirstMember(value, "digest")) {
        const ojson pd = ojson::parse(*d, nullptr, false);
        if (!pd.is_string()) return NotAResult("policy digest is not a string");
        out.policy_digest = pd.get<std::string>();
      }
      out.policy_json = std::string(value);
    }
  }
  if (!has_metrics) return NotAResult("no metrics");
  return out;
}

// Canonical form: `{...,"digest":"<64 hex digits>"}` whose digest is that of the same
// bytes with the digest member cut out. Returns nullopt when `doc` is not in that form.
std::optional<absl::StatusOr<ResultParts>> ReadCanonical(std::string_view doc) {
  constexpr std::string_view kDigest = kDigestMember;  // as the worker writes it (worker/job/job.h)
  constexpr size_t kHex = 64;
  constexpr size_t kTail = kDigest.size() + kHex + 2;  // + "}
  if (doc.size() <= kTail + 1 || doc.front() != '{' || doc.substr(doc.size() - 2) != "\"}") {
    return std::nullopt;
  }
  const size_t cut = doc.size() - kTail;
  if (doc.substr(cut, kDigest.size()) != kDigest) return std::nullopt;
  const std::string_view digest = doc.substr(cut + kDigest.size(), kHex);
  for (char c : digest) {
    if (!IsHex(c)) return std::nullopt;
  }
  // The digest is of the document with its digest member cut out: the bytes before the
  // cut and a closing brace. The members are read from the document as it is (the same
  // members, and the digest last), so nothing is copied.
  if (Sha256Hex(doc.substr(0, cut), "}") != digest) return std::nullopt;  // the DOM path says what is wrong
  auto members = Members(doc);
  if (!members || members->empty() || members->back().first != "digest") return std::nullopt;
  members->pop_back();
  auto parts = PartsOf(*members, digest);
  if (parts.ok()) parts->canonical = true;
  return parts;
}

// Any other form: parsed, the digest member taken out, re-serialised compactly (the
// canonical bytes) and hashed.
absl::StatusOr<ResultParts> ReadAnyForm(std::string_view text) {
  // The grammar first: the parser would take any depth, and writing the document out
  // again recurses a level per bracket (a deep enough one overflows the stack).
  if (!IsJson(text)) return NotAResult("not JSON, or nested deeper than 64 levels");
  ojson doc = ojson::parse(text, nullptr, false);
  if (doc.is_discarded() || !doc.is_object()) return NotAResult("not a JSON object");
  if (!doc.contains("metrics")) return NotAResult("no metrics");
  auto digest = doc.find("digest");
  if (digest == doc.end() || !digest->is_string()) return NotAResult("no digest");
  const std::string want = digest->get<std::string>();
  doc.erase("digest");
  const std::string body = doc.dump();
  if (Sha256Hex(body) != want) return absl::DataLossError("result digest does not match its content");
  auto members = Members(body);
  if (!members) return NotAResult("nested deeper than 64 levels");
  return PartsOf(*members, want);
}

}  // namespace

bool IsJson(std::string_view text) {
  Scanner s(text);
  s.SkipSpace();
  if (!s.Value(0)) return false;
  s.SkipSpace();
  return s.AtEnd();
}

absl::StatusOr<ResultParts> ReadResultDocument(std::string_view doc) {
  while (!doc.empty() && (doc.back() == '\n' || doc.back() == ' ' || doc.back() == '\r'))
    doc.remove_suffix(1);
  if (auto canonical = ReadCanonical(doc)) return *std::move(canonical);
  return ReadAnyForm(doc);
}

}  // namespace tells
