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
// Reads a whole file (binary); false if it cannot be opened.
bool ReadWholeFile(const std::string& path, std::string* out);

}  // namespace tells
