#include "common/base/files.h"

#include <fstream>

#include "common/base/strings.h"

namespace tells {

absl::StatusOr<std::string> ReadFile(const std::filesystem::path& path, size_t limit) {
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(status))
    return absl::NotFoundError(Cat(path.string(), ": cannot open file"));
  if (!std::filesystem::is_regular_file(status)) {
    return absl::InvalidArgumentError(Cat(path.string(), ": not a regular file"));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(Cat(path.string(), ": cannot open file"));
  std::string text;
  char buf[1 << 16];
  while (in.read(buf, sizeof buf) || in.gcount() > 0) {
    text.append(buf, static_cast<size_t>(in.gcount()));
    if (text.size() > limit) {
      return absl::InvalidArgumentError(
          Cat(path.string(), ": file is larger than the limit of ", limit, " bytes"));
    }
  }
  if (in.bad()) return absl::DataLossError(Cat(path.string(), ": read failed"));
  return text;
}

absl::Status WriteFileAtomically(const std::filesystem::path& path, std::string_view data) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  bool written = false;
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out.write(data.data(), static_cast<std::streamsize>(data.size()));
    out.flush();
    written = static_cast<bool>(out);
  }
  std::error_code ec;
  if (written) std::filesystem::rename(tmp, path, ec);
  if (!written || ec) {
    std::filesystem::remove(tmp, ec);
    return absl::ResourceExhaustedError(Cat("cannot write ", path.string(), " (disk full?)"));
  }
  return absl::OkStatus();
}

}  // namespace tells
