// Job documents (`tells-worker once`, the job field of a result): parsed, validated and
// keyed, or refused with the field that is wrong.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string_view>

#include "common/job/job.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  // Files a job names are looked for in a folder that has none.
  static const std::filesystem::path empty = [] {
    auto p = std::filesystem::temp_directory_path() / "tells-fuzz-job-empty";
    std::filesystem::create_directories(p);
    return p;
  }();
  auto job = tells::ParseJobText(text, "fuzz.json", empty);
  if (job.ok() && job->key.size() != 64) __builtin_trap();
  return 0;
}
