#pragma once
// Shapes and byte counts as messages and reports print them, one spelling for
// every room.
#include <cstdint>
#include <string>
#include <vector>

namespace r3 {

// Product of the dimensions (1 for a scalar's empty shape).
int64_t shape_numel(const std::vector<int64_t>& shape);
// "[1, 3, 64, 80]"
std::string shape_string(const std::vector<int64_t>& shape);

// "12.5 MiB": one decimal, always in MiB (out-of-memory messages compare sizes).
std::string format_mib(uint64_t bytes);
// "12 MiB": whole MiB, rounded down (weight group sizes, which are large).
std::string format_whole_mib(uint64_t bytes);
// "2 GiB", "128 MiB", "512 B": three significant digits in the largest unit that fits.
std::string format_bytes(uint64_t bytes);

}  // namespace r3
