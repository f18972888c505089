// Sweep files as the coordinator reads them: any text either expands or is refused with
// a message; nothing crashes, hangs or grows without bound.
#include <cstddef>
#include <cstdint>
#include <map>
#include <string>

#include "server/sweep.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  tells::SweepLimits limits;
  limits.max_jobs = 2000;  // a sweep's size is checked before it is expanded; small keeps runs fast
  const std::map<std::string, std::string> files = {{"maps/m.txt", "map:\nG0 . G1\n. . .\n"}};
  for (const std::string& doc : tells::SweepDocuments(text)) {
    auto plan = tells::ExpandSweep(doc, "fuzz.yaml", files, limits);
    if (plan.ok() && plan->size() > limits.max_jobs) __builtin_trap();
  }
  return 0;
}
