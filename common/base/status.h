// Error propagation for functions that return absl::Status or absl::StatusOr.
//
//   RETURN_IF_ERROR(store->Apply(batch));          // returns the error, if any
//   ASSIGN_OR_RETURN(auto plan, ExpandSweep(...));  // declares plan from the value
// ASSIGN_OR_RETURN is several statements: inside an if, give it braces.
#pragma once

#include <string_view>
#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace tells {

// A status's message as a std::string_view (Debian's abseil has a string_view of its own).
inline std::string_view MessageOf(const absl::Status& s) { return {s.message().data(), s.message().size()}; }

}  // namespace tells

namespace tells::internal {

inline absl::Status StatusOf(absl::Status s) { return s; }
template <class T>
absl::Status StatusOf(const absl::StatusOr<T>& s) {
  return s.status();
}

}  // namespace tells::internal

#define TELLS_STATUS_CONCAT_INNER(a, b) a##b
#define TELLS_STATUS_CONCAT(a, b) TELLS_STATUS_CONCAT_INNER(a, b)
// NOLINTBEGIN(bugprone-macro-parentheses): tmp and st are names, lhs may be a declaration.
#define TELLS_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                                \
  if (!tmp.ok()) return tmp.status();               \
  lhs = *std::move(tmp)
#define TELLS_RETURN_IF_ERROR_IMPL(st, expr)                                      \
  do {                                                                            \
    if (absl::Status st = ::tells::internal::StatusOf(expr); !st.ok()) return st; \
  } while (false)
// NOLINTEND(bugprone-macro-parentheses)
#define RETURN_IF_ERROR(expr) TELLS_RETURN_IF_ERROR_IMPL(TELLS_STATUS_CONCAT(tells_status_, __LINE__), expr)

#define ASSIGN_OR_RETURN(lhs, expr) \
  TELLS_ASSIGN_OR_RETURN_IMPL(TELLS_STATUS_CONCAT(tells_statusor_, __LINE__), lhs, expr)
