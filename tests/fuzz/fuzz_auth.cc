// Auth files: any text is tokens with roles or a message naming the line.
#include <cstddef>
#include <cstdint>
#include <string>

#include "server/auth.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  auto auth = tells::Auth::FromText(text, "fuzz.txt");
  if (auth.ok() && !auth->enabled()) __builtin_trap();
  return 0;
}
