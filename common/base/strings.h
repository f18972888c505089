// Small string helpers. Debian's abseil is built with its own absl::string_view, which
// does not accept std::string_view, so the project formats through fmt (which spdlog
// brings) instead of absl/strings.
#pragma once

#include <fmt/format.h>
#include <fmt/std.h>

#include <iterator>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "absl/strings/string_view.h"

#ifndef ABSL_USES_STD_STRING_VIEW
// Debian's abseil has a string_view of its own (absl::Status::message() returns one).
template <>
struct fmt::formatter<absl::string_view> : fmt::formatter<fmt::string_view> {
  auto format(absl::string_view s, fmt::format_context& ctx) const {
    return fmt::formatter<fmt::string_view>::format(fmt::string_view(s.data(), s.size()), ctx);
  }
};
#endif

namespace tells {

// Concatenates the arguments as fmt's "{}" writes them. Floating-point numbers are
// refused: say how many digits they get (FormatNumber, or fmt::format directly), because
// a number written into a file or a key must not change with the helper.
template <class... Args>
std::string Cat(const Args&... args) {
  static_assert((!std::is_floating_point_v<Args> && ...), "Cat takes no floating-point numbers");
  std::string out;
  (fmt::format_to(std::back_inserter(out), "{}", args), ...);
  return out;
}

// A number as %g with `digits` significant digits (what a C++ stream writes by default
// with 6).
std::string FormatNumber(double v, int digits = 6);
// The shortest text that reads back as the same double ("0.1", "1e-08").
std::string ShortestNumber(double v);

// Splits on any of `delims`; with skip_empty, drops empty pieces.
std::vector<std::string_view> Split(std::string_view text, std::string_view delims, bool skip_empty);
std::string_view StripWhitespace(std::string_view s);
// A comma-separated list ("role, beta"): its items, stripped (empty pieces between
// commas dropped, as Split's skip_empty drops them).
std::vector<std::string> SplitList(std::string_view text);
std::string Join(const std::vector<std::string>& parts, std::string_view sep);

}  // namespace tells
