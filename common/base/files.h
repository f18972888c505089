// Whole-file reads and atomic writes.
#pragma once

#include <cstddef>
#include <filesystem>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace tells {

inline constexpr size_t kDefaultFileLimit = size_t{64} << 20;

// A regular file's whole content. Errors name the path: NotFound when it cannot be
// opened, InvalidArgument when it is not a regular file (a directory, /dev/zero) or is
// longer than `limit` bytes (read no further than that).
absl::StatusOr<std::string> ReadFile(const std::filesystem::path& path, size_t limit = kDefaultFileLimit);

// Writes `data` to a temporary file beside `path`, then renames it over `path`: a reader
// sees the old content or the new, never part of it. Errors name the path.
absl::Status WriteFileAtomically(const std::filesystem::path& path, std::string_view data);

}  // namespace tells
