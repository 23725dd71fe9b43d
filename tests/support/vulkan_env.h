#pragma once
// The Vulkan context tests share: created on first use with the Khronos
// validation layer on (REGIST3R_TEST_VALIDATION=0 turns it off for local
// timing runs, never in CI). VulkanTest fails the test during which any
// validation message appeared; the environment checks once more at exit.
#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "core/error.h"
#include "runtime/runtime.h"

namespace r3::test {

Context& context();

class VulkanTest : public ::testing::Test {
 protected:
  void SetUp() override;
  void TearDown() override;
  Context& ctx() { return context(); }
  size_t messages_before_ = 0;
};

// Seeded uniform random values in [lo, hi).
std::vector<float> random_floats(size_t n, uint32_t seed, float lo = -1.f, float hi = 1.f);

// A device tensor from host values, and an output tensor poisoned with NaN.
DeviceTensor upload(const std::vector<int64_t>& shape, const std::vector<float>& values, const char* label = "input");
DeviceTensor poisoned(const std::vector<int64_t>& shape, const char* label = "output");
// A float16 device tensor of `values`; `values` is rounded in place to what it holds.
DeviceTensor upload_f16(const std::vector<int64_t>& shape, std::vector<float>& values);

}  // namespace r3::test
