// Result messages as a worker sends them: any bytes are refused or checked whole, by the
// check the coordinator runs before recording one.
#include <cstddef>
#include <cstdint>

#include "server/checked_result.h"
#include "tells/v1/tells.pb.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  tells::v1::CompletedJob completed;
  if (!completed.ParseFromArray(data, static_cast<int>(size))) return 0;
  auto checked = tells::CheckCompletedResult(completed.result(), completed.key());
  if (checked.ok() && checked->key != completed.key()) __builtin_trap();
  return 0;
}
