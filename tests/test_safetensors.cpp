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

// float16 conversion: tests/test_dtype.cpp (against F16C and a table of known bit pairs).

TEST(Safetensors, ReadsGoldenInputs) {
  R3_REQUIRE_GOLDEN(path, "regist3r_tiny/inputs.safetensors");
  auto f = SafetensorsFile::open(path);
  EXPECT_EQ(f.at("img").shape, (std::vector<int64_t>{1, 3, 64, 80}));
  EXPECT_EQ(f.at("pts_ref").shape, (std::vector<int64_t>{1, 64, 80, 3}));
}
