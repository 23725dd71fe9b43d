#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <limits>

#include <filesystem>

#include "model/checkpoint/safetensors.h"
#include "tests/support/golden.h"

using namespace r3;

TEST(Safetensors, RoundTrip) {
  auto dir = std::filesystem::temp_directory_path() / "r3_st_roundtrip";
  std::filesystem::create_directories(dir);
  auto path = (dir / "a.safetensors").string();
  auto a = HostTensor::from_floats({2, 3}, {1, 2, 3, 4, 5, 6});
  auto b = HostTensor::from_vector<int32_t>(DType::I32, {3}, {7, -8, 9});
  write_safetensors(path, {{"a", a}, {"b", b}}, {{"kind", "test"}});
  auto f = SafetensorsFile::open(path);
  EXPECT_EQ(f.metadata.at("kind"), "test");
  EXPECT_EQ(f.at("a").shape, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(f.at("a").to_float(), (std::vector<float>{1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(f.at("b").view<int32_t>()[1], -8);
  EXPECT_THROW(f.at("c"), Error);
}

TEST(Safetensors, HalfConversion) {
  for (float v : {0.0f, 1.0f, -2.5f, 65504.0f, 6.1035156e-05f, 5.9604645e-08f, 0.333251953125f})
    EXPECT_EQ(half_to_float(float_to_half(v)), v) << v;
  EXPECT_EQ(float_to_half(1.0f + 1.0f / 4096), float_to_half(1.0f));  // ties to even
}

// The bulk converter (F16C instructions where the CPU has them) rounds exactly
// as the scalar one: ties, subnormals, overflow, infinities, a NaN, signs, and
// a dense sweep of random bit patterns; odd counts exercise the scalar tail.
TEST(Safetensors, BulkHalfConversionMatchesScalar) {
  std::vector<float> v = {0.0f, -0.0f, 1.0f + 1.0f / 4096, 1.0f + 3.0f / 4096, 65504.0f, 65520.0f, 1e6f, -1e6f,
                          5.9604645e-08f, 2.9802322e-08f, 2.98023259e-08f, 1e-10f, 6.097555e-05f,
                          std::numeric_limits<float>::infinity(), -std::numeric_limits<float>::infinity(),
                          std::numeric_limits<float>::quiet_NaN()};
  uint32_t s = 1;
  for (int i = 0; i < 100001; ++i) {
    s = s * 1664525u + 1013904223u;
    float f = std::bit_cast<float>(s);
    if (!std::isnan(f)) v.push_back(f);
  }
  std::vector<uint16_t> bulk(v.size());
  floats_to_halves(v.data(), bulk.data(), v.size());
  for (size_t i = 0; i < v.size(); ++i) {
    if (std::isnan(v[i])) {
      EXPECT_TRUE(std::isnan(half_to_float(bulk[i])));
      continue;
    }
    ASSERT_EQ(bulk[i], float_to_half(v[i])) << "value " << v[i] << " at " << i;
  }
}

TEST(Safetensors, ReadsGoldenInputs) {
  R3_REQUIRE_GOLDEN(path, "regist3r_tiny/inputs.safetensors");
  auto f = SafetensorsFile::open(path);
  EXPECT_EQ(f.at("img").shape, (std::vector<int64_t>{1, 3, 64, 80}));
  EXPECT_EQ(f.at("pts_ref").shape, (std::vector<int64_t>{1, 64, 80, 3}));
}
