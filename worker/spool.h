// The worker's spool: results the coordinator has not recorded yet, one file each
// (job-ID-LEASE.pb, a serialized tells.v1.CompletedJob), written atomically, so that
// they outlive a coordinator that is away and a restart of the worker. Beside them, the
// worker's registration (its id and secret: whoever reads it can speak as this worker, so
// the directory is its owner's alone), which a restarted worker takes up again so that
// its spooled results still answer the leases they were made for.
//
// Thread-safety: the methods touch only the directory; any thread may call them.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "tells/v1/tells.pb.h"

namespace tells {

class Spool {
 public:
  explicit Spool(std::filesystem::path dir) : dir_(std::move(dir)) {}
  const std::filesystem::path& dir() const { return dir_; }

  // Creates the directory if it is missing, readable by its owner only.
  absl::Status Open() const;
  // The registration a previous run kept (worker id, secret), if any.
  std::optional<std::pair<std::string, std::string>> Registration() const;
  absl::Status KeepRegistration(const std::string& worker_id, const std::string& secret) const;
  // Writes a result's file; returns its path. ResourceExhausted if it cannot (disk full).
  absl::StatusOr<std::filesystem::path> Keep(const v1::CompletedJob& result) const;
  // The spooled files: results (.pb) and those an older worker spooled as JSON (.json).
  std::vector<std::filesystem::path> List() const;
  // A spooled result. NotFound if the file is gone; DataLoss if it cannot be read as one
  // (a JSON file of an older worker among them): it should be dropped.
  absl::StatusOr<v1::CompletedJob> Read(const std::filesystem::path& file) const;
  void Remove(const std::filesystem::path& file) const;

  // The (job, lease) a spool file's name gives, nullopt if it is not of that form.
  static std::optional<std::pair<int64_t, int64_t>> IdsOf(const std::filesystem::path& file);

 private:
  std::filesystem::path dir_;
};

}  // namespace tells
