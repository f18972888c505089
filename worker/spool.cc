#include "worker/spool.h"

#include <charconv>

#include "common/base/files.h"
#include "common/base/strings.h"

namespace tells {

namespace {

constexpr const char* kRegistrationFile = "registration";

}  // namespace

absl::Status Spool::Open() const {
  std::error_code ec;
  std::filesystem::create_directories(dir_, ec);
  if (!ec) std::filesystem::permissions(dir_, std::filesystem::perms::owner_all, ec);
  if (ec)
    return absl::UnavailableError(Cat("cannot create spool directory ", dir_.string(), ": ", ec.message()));
  return absl::OkStatus();
}

std::optional<std::pair<std::string, std::string>> Spool::Registration() const {
  auto text = ReadFile(dir_ / kRegistrationFile, 4096);
  if (!text.ok()) return std::nullopt;
  const size_t nl = text->find('\n');
  if (nl == std::string::npos || nl == 0) return std::nullopt;
  std::string secret = text->substr(nl + 1);
  while (!secret.empty() && secret.back() == '\n') secret.pop_back();
  return std::make_pair(text->substr(0, nl), secret);
}

absl::Status Spool::KeepRegistration(const std::string& worker_id, const std::string& secret) const {
  return WriteFileAtomically(dir_ / kRegistrationFile, Cat(worker_id, "\n", secret, "\n"));
}

absl::StatusOr<std::filesystem::path> Spool::Keep(const v1::CompletedJob& result) const {
  const std::filesystem::path file = dir_ / Cat("job-", result.job_id(), "-", result.lease_id(), ".pb");
  if (auto st = WriteFileAtomically(file, result.SerializeAsString()); !st.ok()) return st;
  return file;
}

std::vector<std::filesystem::path> Spool::List() const {
  std::vector<std::filesystem::path> files;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(dir_, ec)) {
    if (e.path().extension() == ".pb" || e.path().extension() == ".json") files.push_back(e.path());
  }
  return files;
}

absl::StatusOr<v1::CompletedJob> Spool::Read(const std::filesystem::path& file) const {
  std::error_code ec;
  if (!std::filesystem::exists(file, ec)) return absl::NotFoundError(Cat(file.string(), ": gone"));
  auto text = ReadFile(file);
  v1::CompletedJob result;
  if (!text.ok() || file.extension() != ".pb" || !result.ParseFromString(*text)) {
    return absl::DataLossError(Cat(file.string(), ": not a spooled result"));
  }
  return result;
}

void Spool::Remove(const std::filesystem::path& file) const {
  std::error_code ec;
  std::filesystem::remove(file, ec);
}

std::optional<std::pair<int64_t, int64_t>> Spool::IdsOf(const std::filesystem::path& file) {
  const std::string name = file.filename().string();
  if (!name.starts_with("job-")) return std::nullopt;
  const char* end = name.data() + name.size();
  int64_t job = 0;
  int64_t lease = 0;
  const auto [dash, parsed] = std::from_chars(name.data() + 4, end, job);
  if (parsed != std::errc() || dash == end || *dash != '-') return std::nullopt;
  if (std::from_chars(dash + 1, end, lease).ec != std::errc()) return std::nullopt;
  return std::make_pair(job, lease);
}

}  // namespace tells
