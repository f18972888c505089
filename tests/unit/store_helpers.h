// What the store tests share: fresh database paths, WAL sizes, a sweep of n jobs.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "common/base/strings.h"
#include "server/store.h"

namespace tells {

// A database path in the test directory, with no file, WAL or shared memory of an
// earlier run left at it.
inline std::string FreshDbPath(const std::string& name) {
  std::string path = ::testing::TempDir() + "/store_" + name + ".db";
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(path + suffix);
  return path;
}

// Frames in a database's WAL file, from its size (a 32-byte header, then frames of a
// 24-byte header and a 4096-byte page): with checkpoints off it only grows.
inline uint64_t WalFrames(const std::string& db_path) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(db_path + "-wal", ec);
  return ec || size < 32 ? 0 : (size - 32) / (24 + 4096);
}

inline Batch SweepWithJobs(int64_t sweep, int64_t first_job, int n) {
  Batch b;
  b.sweeps.push_back(SweepRow{sweep, "s", "s.yaml", "name: s", 0, false, 1000, "", ""});
  b.jobs.resize(n);
  for (int i = 0; i < n; ++i) {
    JobRow& j = b.jobs[i];
    j.id = first_job + i;
    j.sweep_id = sweep;
    j.role = Role::kAlice;
    j.config_json = "{}";
    j.key = Cat("k", first_job + i);
    j.state = JobState::kPending;
  }
  return b;
}

}  // namespace tells
