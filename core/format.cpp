#include "core/format.h"

#include <sstream>

namespace r3 {

int64_t shape_numel(const std::vector<int64_t>& shape) {
  int64_t n = 1;
  for (auto d : shape) n *= d;
  return n;
}

std::string shape_string(const std::vector<int64_t>& shape) {
  std::string s = "[";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + "]";
}

std::string format_mib(uint64_t bytes) {
  std::ostringstream os;
  os.precision(1);
  os << std::fixed << double(bytes) / double(1 << 20) << " MiB";
  return os.str();
}

std::string format_whole_mib(uint64_t bytes) { return std::to_string(bytes >> 20) + " MiB"; }

std::string format_bytes(uint64_t bytes) {
  std::ostringstream os;
  os.precision(3);
  if (bytes >= (uint64_t(1) << 30)) os << double(bytes) / double(1 << 30) << " GiB";
  else if (bytes >= (uint64_t(1) << 20)) os << double(bytes) / double(1 << 20) << " MiB";
  else os << bytes << " B";
  return os.str();
}

}  // namespace r3
