// Texts users typed, made safe for where they are shown: names checked against a safe set,
// and any text escaped before it reaches a terminal or a log line.
#pragma once

#include <string>
#include <string_view>

#include "absl/status/status.h"

namespace tells {

// What a sweep or worker name may be: letters, digits and `._-`, 1 to 128 of them.
inline constexpr size_t kMaxNameLength = 128;
inline constexpr std::string_view kNameRule = "letters, digits, '.', '_' and '-' only, 1 to 128 of them";
// OK, or InvalidArgument "'NAME' is not allowed: a name is ..." (the name escaped).
absl::Status CheckName(std::string_view name);

// `text` with every control character (C0, DEL, C1), and every byte that is not part of
// well-formed UTF-8, written as \xNN: one line, and nothing a terminal acts on.
std::string Printable(std::string_view text);

// `text` as the inside of a JSON string: quotes, backslashes and control characters
// escaped, bytes that are not UTF-8 replaced by U+FFFD.
std::string JsonStringBody(std::string_view text);

}  // namespace tells
