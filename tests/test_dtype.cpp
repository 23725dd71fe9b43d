// float16 <-> float32 conversion (core/dtype.h) against references that are
// not our converter: a table of known bit pairs (everywhere), the rounding
// rule itself at every tie of the half range (everywhere), and the x86 F16C
// instructions where the CPU has them (checked at run time).
#include <gtest/gtest.h>

#if defined(__x86_64__)
#include <immintrin.h>
#endif

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <vector>

#include "core/dtype.h"

using namespace r3;

namespace {

uint32_t bits(float f) { return std::bit_cast<uint32_t>(f); }
float from_bits(uint32_t b) { return std::bit_cast<float>(b); }

struct HalfPair {
  uint16_t half;
  uint32_t float_bits;
  const char* what;
};

// Exact in both directions: every half value is a float.
const HalfPair kExactPairs[] = {
    {0x0000, 0x00000000, "+0"},
    {0x8000, 0x80000000, "-0"},
    {0x0001, 0x33800000, "smallest subnormal 2^-24"},
    {0x8001, 0xb3800000, "negative smallest subnormal"},
    {0x0002, 0x34000000, "subnormal 2^-23"},
    {0x0155, 0x37aa8000, "subnormal 341 * 2^-24"},
    {0x03ff, 0x387fc000, "largest subnormal 1023 * 2^-24"},
    {0x0400, 0x38800000, "smallest normal 2^-14"},
    {0x3555, 0x3eaaa000, "0.333251953125"},
    {0x3c00, 0x3f800000, "1"},
    {0x3c01, 0x3f802000, "1 + 2^-10"},
    {0xbc00, 0xbf800000, "-1"},
    {0xc100, 0xc0200000, "-2.5"},
    {0x7bff, 0x477fe000, "65504, largest finite"},
    {0xfbff, 0xc77fe000, "-65504"},
    {0x7c00, 0x7f800000, "+inf"},
    {0xfc00, 0xff800000, "-inf"},
    {0x7e00, 0x7fc00000, "quiet NaN"},
};

// float32 -> float16 where rounding happens: ties to even, overflow, underflow.
const HalfPair kRoundedPairs[] = {
    {0x3c00, 0x3f801000, "1 + 2^-11: tie between 0x3c00 and 0x3c01, to even"},
    {0x3c01, 0x3f801001, "just above that tie"},
    {0x3c00, 0x3f800fff, "just below that tie"},
    {0x3c02, 0x3f803000, "1 + 3 * 2^-11: tie between 0x3c01 and 0x3c02, to even"},
    {0x2e66, 0x3dcccccd, "0.1f"},
    {0x3555, 0x3eaaaaab, "1/3f"},
    {0x7bff, 0x477fefff, "just below 65520"},
    {0x7c00, 0x477ff000, "65520: tie between 65504 (odd) and 65536, to even: inf"},
    {0x7c00, 0x49742400, "1e6"},
    {0xfc00, 0xc9742400, "-1e6"},
    {0x7c00, 0x7f7fffff, "largest float"},
    {0x0000, 0x33000000, "2^-25: tie between 0 and 2^-24, to even: 0"},
    {0x8000, 0xb3000000, "-2^-25: -0"},
    {0x0001, 0x33000001, "just above 2^-25"},
    {0x0002, 0x33c00000, "3 * 2^-25: tie between 1 and 2 units, to even"},
    {0x0000, 0x32800000, "2^-26"},
    {0x0000, 0x00000001, "smallest float subnormal"},
    {0x8000, 0x80000001, "negative smallest float subnormal"},
    {0x0400, 0x387fe000, "1023.5 * 2^-24: tie between largest subnormal (odd) and smallest normal"},
    {0x03ff, 0x387fdfff, "just below that tie"},
    {0xfe00, 0xffc00000, "negative quiet NaN"},
};

TEST(Float16, KnownBitPairs) {
  for (const HalfPair& p : kExactPairs) {
    SCOPED_TRACE(p.what);
    EXPECT_EQ(bits(half_to_float(p.half)), p.float_bits);
    EXPECT_EQ(float_to_half(from_bits(p.float_bits)), p.half);
  }
  for (const HalfPair& p : kRoundedPairs) {
    SCOPED_TRACE(p.what);
    EXPECT_EQ(float_to_half(from_bits(p.float_bits)), p.half);
  }
  // NaN payloads are not specified bit for bit (F16C keeps the top mantissa
  // bits, we do not): a NaN stays a NaN of its sign, never an infinity.
  for (uint32_t nan_bits : {0x7f800001u, 0x7fc12345u, 0xff800001u, 0xffffffffu}) {
    const uint16_t h = float_to_half(from_bits(nan_bits));
    EXPECT_EQ(h & 0x7c00, 0x7c00) << std::hex << nan_bits;
    EXPECT_NE(h & 0x03ff, 0) << std::hex << nan_bits;
    EXPECT_EQ(bool(h & 0x8000), bool(nan_bits >> 31)) << std::hex << nan_bits;
  }
  for (uint16_t h : {uint16_t(0x7c01), uint16_t(0x7dff), uint16_t(0xfe01)}) {
    EXPECT_TRUE(std::isnan(half_to_float(h))) << std::hex << h;
    EXPECT_EQ(std::signbit(half_to_float(h)), bool(h & 0x8000)) << std::hex << h;
  }
}

// Every one of the 65536 halves: a finite one converts to the float with the
// same value (sign, exponent and mantissa rebuilt from the bit fields here),
// and back to itself.
TEST(Float16, EveryHalfToFloatAndBack) {
  for (uint32_t h = 0; h < 0x10000; ++h) {
    const float f = half_to_float(uint16_t(h));
    const uint32_t exp = (h >> 10) & 0x1f, man = h & 0x3ff;
    const double sign = (h & 0x8000) ? -1.0 : 1.0;
    if (exp == 31) {
      if (man == 0)
        ASSERT_EQ(f, float(sign * INFINITY)) << std::hex << h;
      else
        ASSERT_TRUE(std::isnan(f)) << std::hex << h;
      continue;
    }
    const double value = exp == 0 ? sign * std::ldexp(double(man), -24) : sign * std::ldexp(double(man + 1024), int(exp) - 25);
    ASSERT_EQ(double(f), value) << std::hex << h;
    ASSERT_EQ(std::signbit(f), bool(h & 0x8000)) << std::hex << h;
    ASSERT_EQ(float_to_half(f), h) << std::hex << h;
  }
}

// Round to nearest even at every tie of the half range: between two
// neighbouring finite halves (of both signs) the float midpoint (exact in
// float32) goes to the even one, the floats beside it to the nearer one.
TEST(Float16, EveryTieRoundsToEven) {
  for (uint32_t sign : {0u, 0x8000u}) {
    for (uint32_t h = 0; h < 0x7bff; ++h) {
      const uint16_t lo = uint16_t(sign | h), hi = uint16_t(sign | (h + 1));
      const float mid = float((double(half_to_float(lo)) + double(half_to_float(hi))) / 2);
      ASSERT_EQ(double(mid), (double(half_to_float(lo)) + double(half_to_float(hi))) / 2) << "midpoint not exact";
      const uint16_t even = (h & 1) ? hi : lo;
      ASSERT_EQ(float_to_half(mid), even) << std::hex << "tie between " << lo << " and " << hi;
      ASSERT_EQ(float_to_half(std::nextafter(mid, 0.0f)), lo) << std::hex << "below the tie above " << lo;
      ASSERT_EQ(float_to_half(std::nextafter(mid, sign ? -INFINITY : INFINITY)), hi) << std::hex << "above the tie below " << hi;
    }
  }
}

// Many float32 bit patterns through the bulk converter (F16C where the CPU
// has it, the scalar code otherwise): the same halves as the scalar converter.
std::vector<float> sample_floats() {
  std::vector<float> v;
  for (const HalfPair& p : kRoundedPairs) v.push_back(from_bits(p.float_bits));
  for (const HalfPair& p : kExactPairs) v.push_back(from_bits(p.float_bits));
  uint32_t s = 1;
  for (int i = 0; i < 1000001; ++i) {  // odd: the bulk converter's scalar tail runs too
    s = s * 1664525u + 1013904223u;
    v.push_back(from_bits(s));
  }
  return v;
}

bool same_half(uint16_t a, uint16_t b) {
  const bool a_nan = (a & 0x7c00) == 0x7c00 && (a & 0x3ff), b_nan = (b & 0x7c00) == 0x7c00 && (b & 0x3ff);
  return a_nan || b_nan ? a_nan && b_nan && (a & 0x8000) == (b & 0x8000) : a == b;
}

TEST(Float16, BulkConverterMatchesScalar) {
  const std::vector<float> v = sample_floats();
  std::vector<uint16_t> bulk(v.size());
  floats_to_halves(v.data(), bulk.data(), v.size());
  for (size_t i = 0; i < v.size(); ++i)
    ASSERT_TRUE(same_half(bulk[i], float_to_half(v[i]))) << std::hex << "float bits " << bits(v[i]) << ": bulk " << bulk[i]
                                                         << ", scalar " << float_to_half(v[i]);
}

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
__attribute__((target("f16c"))) uint16_t f16c_float_to_half(float f) {
  return uint16_t(_cvtss_sh(f, _MM_FROUND_TO_NEAREST_INT));
}
__attribute__((target("f16c"))) float f16c_half_to_float(uint16_t h) { return _cvtsh_ss(h); }
#endif

// The x86 F16C instructions (IEEE 754 conversions in hardware) as the
// reference: every half, the ties, and a million random float32 patterns.
TEST(Float16, MatchesF16CInstructions) {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  if (!__builtin_cpu_supports("f16c")) GTEST_SKIP() << "this CPU has no F16C instructions (the table tests above still ran)";
  for (uint32_t h = 0; h < 0x10000; ++h) {
    const float ours = half_to_float(uint16_t(h)), hw = f16c_half_to_float(uint16_t(h));
    if (std::isnan(hw))
      ASSERT_TRUE(std::isnan(ours) && std::signbit(ours) == std::signbit(hw)) << std::hex << h;
    else
      ASSERT_EQ(bits(ours), bits(hw)) << std::hex << h;
  }
  std::vector<float> v = sample_floats();
  for (uint32_t h = 0; h < 0x7bff; ++h) {  // the ties and their neighbours
    const float mid = float((double(half_to_float(uint16_t(h))) + double(half_to_float(uint16_t(h + 1)))) / 2);
    for (float f : {mid, std::nextafter(mid, 0.0f), std::nextafter(mid, INFINITY)}) {
      v.push_back(f);
      v.push_back(-f);
    }
  }
  for (float f : v)
    ASSERT_TRUE(same_half(float_to_half(f), f16c_float_to_half(f)))
        << std::hex << "float bits " << bits(f) << ": ours " << float_to_half(f) << ", F16C " << f16c_float_to_half(f);
#else
  GTEST_SKIP() << "not an x86-64 build: no F16C reference (the table tests above still ran)";
#endif
}

}  // namespace
