#pragma once
// Peak resident host memory of this process (benchmarks and the reconstruct
// summary report it beside the peak device memory).
#include <sys/resource.h>

#include <cstddef>

namespace r3 {

// ru_maxrss: kilobytes on Linux. Memory-mapped checkpoint pages count once touched.
inline size_t peak_rss_bytes() {
  rusage u{};
  if (getrusage(RUSAGE_SELF, &u) != 0) return 0;
  return size_t(u.ru_maxrss) * 1024;
}

}  // namespace r3
