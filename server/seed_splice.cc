#include "server/seed_splice.h"

#include <charconv>
#include <limits>

#include "common/base/sha256.h"
#include "common/base/strings.h"
#include "common/base/version.h"

namespace tells {
namespace {

constexpr int64_t kPlaceholder = std::numeric_limits<int64_t>::min();

// Splits `text` around its one `"seed":<placeholder>` value.
bool Cut(const std::string& text, std::string* head, std::string* tail) {
  const std::string member = Cat("\"seed\":", kPlaceholder);
  const size_t at = text.find(member);
  if (at == std::string::npos || text.find(member, at + 1) != std::string::npos) return false;
  const size_t value = at + member.size() - Cat(kPlaceholder).size();
  *head = text.substr(0, value);
  *tail = text.substr(at + member.size());
  return true;
}

}  // namespace

std::optional<SeedSplice> SeedSplice::Of(nlohmann::ordered_json normalized) {
  normalized["seed"] = kPlaceholder;
  SeedSplice s;
  if (!Cut(nlohmann::json(normalized).dump(), &s.doc_head_, &s.doc_tail_)) return std::nullopt;
  if (!Cut(Cat(kTrainingVersion, "\n", normalized.dump()), &s.key_head_, &s.key_tail_)) return std::nullopt;
  return s;
}

PlannedAlice SeedSplice::Job(int64_t seed) const {
  char digits[24];
  const auto end = std::to_chars(digits, digits + sizeof digits, seed).ptr;
  const std::string_view d(digits, static_cast<size_t>(end - digits));
  std::string doc;
  doc.reserve(doc_head_.size() + d.size() + doc_tail_.size());
  doc.append(doc_head_).append(d).append(doc_tail_);
  return PlannedAlice{std::move(doc), Sha256Hex(Cat(key_head_, d), key_tail_)};
}

}  // namespace tells
