// How big the texts a job or a sweep is made of may be.
#pragma once

#include <cstddef>

namespace tells {

inline constexpr size_t kMaxJobBytes = size_t{8} << 20;    // a job document (a keydoor policy is ~20 kB)
inline constexpr size_t kMaxMapBytes = size_t{64} << 10;   // a map file (a 32 x 32 map is ~1 kB)
inline constexpr size_t kMaxSweepBytes = size_t{1} << 20;  // a sweep file

}  // namespace tells
