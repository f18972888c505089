#include "server/yaml_values.h"

#include <cctype>
#include <charconv>
#include <limits>

#include "common/base/strings.h"

namespace tells {

using json = nlohmann::json;

std::string Where(std::string_view source, const YAML::Mark& m) {
  return Cat(source, ":", m.line + 1, ":", m.column + 1);
}

absl::Status FailAt(std::string_view source, const YAML::Node& at, std::string_view field,
                    std::string_view why) {
  return absl::InvalidArgumentError(Cat(Where(source, at.Mark()), ": ", field, ": ", why));
}

json ScalarToJson(const YAML::Node& n) {
  const std::string& s = n.Scalar();
  if (n.Tag() == "!") return s;
  if (s == "true" || s == "True" || s == "TRUE") return true;
  if (s == "false" || s == "False" || s == "FALSE") return false;
  if (s == "null" || s == "~" || s.empty()) return nullptr;
  int64_t i = 0;
  auto [iend, iec] = std::from_chars(s.data(), s.data() + s.size(), i);
  if (iec == std::errc() && iend == s.data() + s.size()) return i;
  std::string lower = s;
  for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (lower == ".nan") return std::numeric_limits<double>::quiet_NaN();
  if (lower == ".inf" || lower == "+.inf") return std::numeric_limits<double>::infinity();
  if (lower == "-.inf") return -std::numeric_limits<double>::infinity();
  double d = 0;
  auto [dend, dec] = std::from_chars(s.data(), s.data() + s.size(), d);
  if (dec == std::errc() && dend == s.data() + s.size()) return d;
  return s;
}

}  // namespace tells
