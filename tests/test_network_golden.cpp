// Network parity with the official PyTorch outputs on every golden model case:
// all outputs and every intermediate within 1e-5 relative and 1e-4 centred
// with float32 weights, within 1e-2 by both measures with float16 weight
// storage (the bar for making f16 the default, issue #6). The measured
// figures are beside the bounds in tests/support/golden.h; each run prints its own.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>

#include "model/architecture/weight_schema.h"
#include "model/golden_io.h"
#include "model/network_from_checkpoint.h"
#include "model/networks.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

using namespace r3;

namespace {

class NetworkGolden : public r3::test::VulkanTest, public ::testing::WithParamInterface<std::string> {};

// The largest error of a case by each measure, and where.
struct WorstError {
  double rel = 0, rel_centered = 0;
  std::string rel_at, centered_at;
  void add(const std::string& name, const r3::test::Comparison& c) {
    if (c.rel >= rel) rel = c.rel, rel_at = name;
    if (c.rel_centered >= rel_centered) rel_centered = c.rel_centered, centered_at = name;
  }
  double either() const { return std::max(rel, rel_centered); }
  void print(const char* storage, const std::string& name) const {
    std::printf("[ %-7s ] %s: worst rel %.3g (%s), worst centred %.3g (%s)\n", storage, name.c_str(), rel, rel_at.c_str(),
                rel_centered, centered_at.c_str());
  }
};

// Compares in forward order; the first failure names the layer that diverges.
// `worst` (optional) receives the largest error by each measure.
void expect_matches(const TensorMap& out, const SafetensorsFile& expected, const ModelDescription& cfg,
                    double rel_tol, double centered_tol, WorstError* worst = nullptr) {
  size_t compared = 0;
  std::string first_bad;
  for (auto& name : forward_tensor_order(cfg)) {
    if (!expected.has(name)) continue;
    auto it = out.find(name);
    ASSERT_NE(it, out.end()) << "network did not produce '" << name << "'";
    ASSERT_EQ(it->second.shape, expected.at(name).shape) << name;
    auto cmp = r3::test::compare(it->second.to_float(), expected.at(name).to_float());
    ++compared;
    if (worst) worst->add(name, cmp);
    if (!cmp.within(rel_tol, centered_tol) && first_bad.empty()) first_bad = name;
    EXPECT_TRUE(cmp.within(rel_tol, centered_tol)) << name << ": " << cmp.str();
  }
  EXPECT_TRUE(first_bad.empty()) << "first diverging tensor: " << first_bad;
  // Every expected tensor was compared.
  size_t expected_count = 0;
  for (auto& [k, v] : expected.tensors) expected_count += k.rfind("__", 0) != 0;
  EXPECT_EQ(compared, expected_count);
}

TEST_P(NetworkGolden, MatchesOfficialOutputs) {
  R3_REQUIRE_GOLDEN(dir, GetParam());
  auto model = load_model(dir + "/model.pth");
  auto inputs = SafetensorsFile::open(dir + "/inputs.safetensors");
  auto expected = SafetensorsFile::open(dir + "/expected.safetensors");
  auto net = make_network(ctx(), model.config, model.lookup());
  auto out = run_forward(*net, inputs, /*intermediates=*/true);
  WorstError worst;
  expect_matches(out, expected, model.config, r3::test::kNetworkF32RelTolerance, r3::test::kNetworkF32CenteredTolerance,
                 &worst);
  worst.print("f32", GetParam());
}

INSTANTIATE_TEST_SUITE_P(Cases, NetworkGolden,
                         ::testing::Values("regist3r_tiny", "regist3r_tiny_portrait_b2", "regist3r_realhead_fp16",
                                           "dust3r_tiny", "dust3r_tiny_linear"));

// Float16 weight storage: every tensor within 1e-2 by both measures, on every
// case; the weights really are stored as f16 (half the bytes of the matrices).
class NetworkGoldenF16 : public r3::test::VulkanTest, public ::testing::WithParamInterface<std::string> {};

TEST_P(NetworkGoldenF16, WithinOnePercent) {
  R3_REQUIRE_GOLDEN(dir, GetParam());
  auto model = load_model(dir + "/model.pth");
  auto inputs = SafetensorsFile::open(dir + "/inputs.safetensors");
  auto expected = SafetensorsFile::open(dir + "/expected.safetensors");
  auto net16 = make_network(ctx(), model.config, model.lookup(), WeightStorage::F16);
  auto net32 = make_network(ctx(), model.config, model.lookup(), WeightStorage::F32);
  ASSERT_EQ(net16->weights().storage(), WeightStorage::F16);
  EXPECT_LT(double(net16->weight_bytes()), 0.75 * double(net32->weight_bytes()));
  auto out = run_forward(*net16, inputs, /*intermediates=*/true);
  WorstError worst;
  expect_matches(out, expected, model.config, r3::test::kNetworkF16Tolerance, r3::test::kNetworkF16Tolerance, &worst);
  worst.print("f16", GetParam());
  // Not silently fp32: rounding fp32 weights must show in the outputs, and a
  // checkpoint stored in fp16 must give exactly the fp32-storage outputs.
  bool f16_checkpoint = true;
  for (const WeightSpec& s : weight_schema(model.config))
    if (s.shape.size() >= 2 && s.name.ends_with(".weight"))
      f16_checkpoint = f16_checkpoint && model.lookup()(s.name).dtype == DType::F16;
  auto out32 = run_forward(*net32, inputs, false);
  bool differs = false;
  for (auto& [name, t] : out32) differs = differs || t.to_float() != out.at(name).to_float();
  EXPECT_EQ(differs, !f16_checkpoint);
}

INSTANTIATE_TEST_SUITE_P(Cases, NetworkGoldenF16,
                         ::testing::Values("regist3r_tiny", "regist3r_tiny_portrait_b2", "regist3r_realhead_fp16",
                                           "dust3r_tiny", "dust3r_tiny_linear"));

class NetworkHfCopy : public r3::test::VulkanTest, public ::testing::WithParamInterface<std::string> {};

TEST_P(NetworkHfCopy, SameOutputsAsPth) {
  R3_REQUIRE_GOLDEN(dir, GetParam());
  auto pth = load_model(dir + "/model.pth");
  auto hf = load_model(dir + "/hf");
  auto inputs = SafetensorsFile::open(dir + "/inputs.safetensors");
  auto a = run_forward(*make_network(ctx(), pth.config, pth.lookup()), inputs, false);
  auto b = run_forward(*make_network(ctx(), hf.config, hf.lookup()), inputs, false);
  for (auto& [name, t] : a) EXPECT_EQ(t.to_float(), b.at(name).to_float()) << name;
}

INSTANTIATE_TEST_SUITE_P(Cases, NetworkHfCopy, ::testing::Values("dust3r_tiny", "dust3r_tiny_linear"));

}  // namespace
