#pragma once
// A tensor in host memory: dtype, PyTorch-order shape (batch first), contiguous
// row-major bytes. The bytes are shared (a memory map, a vector, a storage of a
// .pth) through `owner`, so views and copies of the struct are cheap.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/dtype.h"
#include "core/error.h"
#include "core/format.h"

namespace r3 {

struct HostTensor {
  DType dtype = DType::F32;
  std::vector<int64_t> shape;
  std::shared_ptr<const void> owner;           // keeps `data` alive
  const std::byte* data = nullptr;
  size_t nbytes = 0;

  int64_t numel() const;
  std::string shape_str() const;               // "[1, 3, 64, 80]"

  template <class T>
  std::span<const T> view() const {
    return {reinterpret_cast<const T*>(data), nbytes / sizeof(T)};
  }
  // Values converted to float32 (F16, BF16, F64, integers); F32 is copied.
  std::vector<float> to_float() const;

  static HostTensor from_floats(std::vector<int64_t> shape, std::vector<float> values);
  static HostTensor from_bytes(DType dtype, std::vector<int64_t> shape, std::vector<std::byte> bytes);
  template <class T>
  static HostTensor from_vector(DType dtype, std::vector<int64_t> shape, const std::vector<T>& v) {
    std::vector<std::byte> b(v.size() * sizeof(T));
    if (!v.empty()) std::memcpy(b.data(), v.data(), b.size());
    return from_bytes(dtype, std::move(shape), std::move(b));
  }
};

}  // namespace r3
