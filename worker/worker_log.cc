#include "worker/worker_log.h"

#include <time.h>

#include <chrono>
#include <cstdio>
#include <iostream>

#include "common/base/printable.h"

namespace tells {

std::string LogLine(const std::string& msg) {
  const auto now = std::chrono::system_clock::now();
  const auto t = std::chrono::system_clock::to_time_t(now);
  const auto ms =
      std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count() % 1000;
  char buf[48];
  tm local{};
  localtime_r(&t, &local);
  const size_t n = std::strftime(buf, sizeof buf, "%Y-%m-%d %H:%M:%S", &local);
  std::snprintf(buf + n, sizeof buf - n, ".%03d", static_cast<int>(ms));
  // Messages quote the coordinator's errors, which quote what users typed.
  return std::string(buf) + " tells-worker " + Printable(msg) + "\n";
}

void WriteLog(const std::string& lines) {
  if (!lines.empty()) std::cerr << lines << std::flush;
}

}  // namespace tells
