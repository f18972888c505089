#include "server/result_doc.h"

#include <functional>
#include <optional>
#include <utility>
#include <vector>

#include "nlohmann/json.hpp"
#include "worker/train/sha256.h"

namespace tells {
namespace {

using ojson = nlohmann::ordered_json;
using Member = std::pair<std::string_view, std::string_view>;  // raw name (no quotes), raw value

constexpr int kMaxDepth = 64;

bool IsDigit(char c) { return c >= '0' && c <= '9'; }
bool IsHex(char c) { return IsDigit(c) || (c >= 'a' && c <= 'f') || (c >= 'A' && c <= 'F'); }

// A validating JSON scanner that moves over values without building anything.
class Scanner {
 public:
  explicit Scanner(std::string_view s) : p_(s.data()), end_(s.data() + s.size()) {}

  bool AtEnd() const { return p_ == end_; }
  void SkipSpace() {
    while (p_ < end_ && (*p_ == ' ' || *p_ == '\n' || *p_ == '\r' || *p_ == '\t')) ++p_;
  }
  bool Eat(char c) {
    if (p_ < end_ && *p_ == c) {
      ++p_;
      return true;
    }
    return false;
  }

  bool Value(int depth) {
    if (p_ >= end_ || depth > kMaxDepth) return false;
    switch (*p_) {
      case '{':
        return Object(depth, nullptr);
      case '[':
        return Array(depth);
      case '"':
        return String();
      case 't':
        return Word("true");
      case 'f':
        return Word("false");
      case 'n':
        return Word("null");
      default:
        return Number();
    }
  }

  // An object; with `members`, its members' raw names and values in order.
  bool Object(int depth, std::vector<Member>* members) {
    if (!Eat('{')) return false;
    SkipSpace();
    if (Eat('}')) return true;
    while (true) {
      SkipSpace();
      const char* name = p_;
      if (!String()) return false;
      const std::string_view raw_name(name + 1, p_ - name - 2);
      SkipSpace();
      if (!Eat(':')) return false;
      SkipSpace();
      const char* value = p_;
      if (!Value(depth + 1)) return false;
      if (members != nullptr) members->emplace_back(raw_name, std::string_view(value, p_ - value));
      SkipSpace();
      if (Eat('}')) return true;
      if (!Eat(',')) return false;
    }
  }

 private:
  bool Array(int depth) {
    Eat('[');
    SkipSpace();
    if (Eat(']')) return true;
    while (true) {
      SkipSpace();
      if (!Value(depth + 1)) return false;
      SkipSpace();
      if (Eat(']')) return true;
      if (!Eat(',')) return false;
    }
  }

  bool String() {
    if (!Eat('"')) return false;
    while (p_ < end_) {
      const auto c = static_cast<unsigned char>(*p_++);
      if (c == '"') return true;
      if (c < 0x20) return false;
      if (c == '\\') {
        if (p_ >= end_) return false;
        const char e = *p_++;
        if (e == 'u') {
          for (int i = 0; i < 4; ++i, ++p_) {
            if (p_ >= end_ || !IsHex(*p_)) return false;
          }
        } else if (e != '"' && e != '\\' && e != '/' && e != 'b' && e != 'f' && e != 'n' && e != 'r' &&
                   e != 't') {
          return false;
        }
      } else if (c >= 0x80 && !Utf8Tail(c)) {
        return false;
      }
    }
    return false;
  }

  // The continuation bytes of a UTF-8 sequence whose lead byte `c` was just read.
  bool Utf8Tail(unsigned char c) {
    int n = 0;
    if (c >= 0xC2 && c <= 0xDF) {
      n = 1;
    } else if (c >= 0xE0 && c <= 0xEF) {
      n = 2;
    } else if (c >= 0xF0 && c <= 0xF4) {
      n = 3;
    } else {
      return false;
    }
    for (int i = 0; i < n; ++i, ++p_) {
      if (p_ >= end_ || (static_cast<unsigned char>(*p_) & 0xC0) != 0x80) return false;
    }
    return true;
  }

  bool Digits() {
    if (p_ >= end_ || !IsDigit(*p_)) return false;
    while (p_ < end_ && IsDigit(*p_)) ++p_;
    return true;
  }

  bool Number() {
    Eat('-');
    if (Eat('0')) {
      if (p_ < end_ && IsDigit(*p_)) return false;
    } else if (!Digits()) {
      return false;
    }
    if (Eat('.') && !Digits()) return false;
    if (p_ < end_ && (*p_ == 'e' || *p_ == 'E')) {
      ++p_;
      if (!Eat('+')) Eat('-');
      if (!Digits()) return false;
    }
    return true;
  }

  bool Word(std::string_view w) {
    if (static_cast<size_t>(end_ - p_) < w.size() || std::string_view(p_, w.size()) != w) return false;
    p_ += w.size();
    return true;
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
      auto policy = Members(value);
      if (!policy) return NotAResult("policy is not an object");
      for (const auto& [pname, pvalue] : *policy) {
        if (pname != "digest") continue;
        const ojson d = ojson::parse(pvalue, nullptr, false);
        if (!d.is_string()) return NotAResult("policy digest is not a string");
        out.policy_digest = d.get<std::string>();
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
  constexpr std::string_view kDigest = ",\"digest\":\"";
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
  std::string body(doc.substr(0, cut));
  body += '}';
  if (Sha256Hex(body) != digest) return std::nullopt;  // the DOM path says what is wrong
  auto members = Members(body);
  if (!members) return std::nullopt;
  auto parts = PartsOf(*members, digest);
  if (parts.ok()) parts->canonical = true;
  return parts;
}

// Any other form: parsed, the digest member taken out, re-serialised compactly (the
// canonical bytes) and hashed.
absl::StatusOr<ResultParts> ReadAnyForm(std::string_view text) {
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
