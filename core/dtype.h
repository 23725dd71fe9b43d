#pragma once
// Element types shared by host tensors (core/) and device tensors (runtime/).
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace r3 {

enum class DType : uint8_t { F32, F16, BF16, F64, I64, I32, I16, I8, U8, Bool };

size_t dtype_size(DType t);
const char* dtype_name(DType t);               // safetensors spelling: "F32", "I64", ...
bool dtype_from_name(std::string_view name, DType* out);

float half_to_float(uint16_t h);
uint16_t float_to_half(float f);               // round to nearest even
float bfloat16_to_float(uint16_t b);
// Bulk float32 -> float16 (round to nearest even, as float_to_half), with the
// x86 F16C instructions where the CPU has them: model weights are converted at load.
void floats_to_halves(const float* in, uint16_t* out, size_t n);

}  // namespace r3
