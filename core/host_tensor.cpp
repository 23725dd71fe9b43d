#include "core/host_tensor.h"

#include <bit>
#include <cmath>
#include <cstring>
#include <sstream>

namespace r3 {

int64_t HostTensor::numel() const { return shape_numel(shape); }

std::string HostTensor::shape_str() const { return shape_string(shape); }

std::vector<float> HostTensor::to_float() const {
  const size_t n = size_t(numel());
  std::vector<float> out(n);
  auto conv = [&](auto tag) {
    using T = decltype(tag);
    for (size_t i = 0; i < n; ++i) {
      T v;
      std::memcpy(&v, data + i * sizeof(T), sizeof(T));
      out[i] = float(v);
    }
  };
  switch (dtype) {
    case DType::F32: if (n) std::memcpy(out.data(), data, n * 4); break;
    case DType::F16:
      for (size_t i = 0; i < n; ++i) { uint16_t v; std::memcpy(&v, data + 2 * i, 2); out[i] = half_to_float(v); }
      break;
    case DType::BF16:
      for (size_t i = 0; i < n; ++i) { uint16_t v; std::memcpy(&v, data + 2 * i, 2); out[i] = bfloat16_to_float(v); }
      break;
    case DType::F64: conv(double{}); break;
    case DType::I64: conv(int64_t{}); break;
    case DType::I32: conv(int32_t{}); break;
    case DType::I16: conv(int16_t{}); break;
    case DType::I8: conv(int8_t{}); break;
    case DType::U8: case DType::Bool: conv(uint8_t{}); break;
  }
  return out;
}

HostTensor HostTensor::from_bytes(DType dtype, std::vector<int64_t> shape, std::vector<std::byte> bytes) {
  auto holder = std::make_shared<std::vector<std::byte>>(std::move(bytes));
  HostTensor t;
  t.dtype = dtype;
  t.shape = std::move(shape);
  t.data = holder->data();
  t.nbytes = holder->size();
  t.owner = holder;
  if (size_t(t.numel()) * dtype_size(dtype) != t.nbytes)
    throw Error("HostTensor: " + std::to_string(t.nbytes) + " bytes do not match shape " + t.shape_str() +
                " of " + dtype_name(dtype));
  return t;
}

HostTensor HostTensor::from_floats(std::vector<int64_t> shape, std::vector<float> values) {
  return from_vector(DType::F32, std::move(shape), values);
}

}  // namespace r3
