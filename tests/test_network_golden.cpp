// Network parity with the official PyTorch outputs on every golden model case:
// all outputs and every intermediate within 1e-4 relative (both measures).
#include <gtest/gtest.h>

#include <filesystem>

#include "model/golden_io.h"
#include "model/network_from_checkpoint.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

using namespace r3;

namespace {

class NetworkGolden : public r3::test::VulkanTest, public ::testing::WithParamInterface<std::string> {};

// Compares in forward order; the first failure names the layer that diverges.
void expect_matches(const TensorMap& out, const SafetensorsFile& expected, const NetworkConfig& cfg,
                    double tol = 1e-4) {
  size_t compared = 0;
  std::string first_bad;
  for (auto& name : forward_tensor_order(cfg)) {
    if (!expected.has(name)) continue;
    auto it = out.find(name);
    ASSERT_NE(it, out.end()) << "network did not produce '" << name << "'";
    ASSERT_EQ(it->second.shape, expected.at(name).shape) << name;
    auto cmp = r3::test::compare(it->second.to_float(), expected.at(name).to_float());
    ++compared;
    if (!cmp.within(tol) && first_bad.empty()) first_bad = name;
    EXPECT_TRUE(cmp.within(tol)) << name << ": " << cmp.str();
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
  expect_matches(out, expected, model.config);
}

INSTANTIATE_TEST_SUITE_P(Cases, NetworkGolden,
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
