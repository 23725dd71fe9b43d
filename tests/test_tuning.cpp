// Kernel tuning: the configuration format, the table file, and the ops taking
// their configuration from the table (by hand, and measured on first use).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "runtime/ops/attention.h"
#include "runtime/ops/conv2d.h"
#include "runtime/ops/kernel_tuner.h"
#include "runtime/ops/linear.h"
#include "runtime/tuning.h"
#include "tests/support/errors.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

using namespace r3;
using r3::test::error_of;

namespace {

std::filesystem::path temp_file(const std::string& name) {
  auto dir = std::filesystem::temp_directory_path() / ("regist3r_test_tuning_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  return dir / name;
}

TEST(KernelConfig, PrintsAndParses) {
  KernelConfig c;
  c.set("tm", 24).set("tn", 16).set("il", 1);
  EXPECT_EQ(c.str(), "il=1 tm=24 tn=16");
  EXPECT_EQ(KernelConfig::parse(c.str()), c);
  EXPECT_EQ(KernelConfig::parse("  tm=-3 ").get("tm", 0), -3);
  EXPECT_EQ(c.get("missing", 7), 7);
  for (const char* bad : {"tm", "tm=", "=3", "tm=3x", "tm=abc"})
    EXPECT_NE(error_of([&] { KernelConfig::parse(bad); }).find(bad), std::string::npos) << bad;
}

TEST(TuningTable, SavesPerDeviceAndKeepsOtherDevices) {
  const auto path = temp_file("table.json");
  std::filesystem::remove(path);
  {
    TuningTable a;
    a.open(path.string(), "device A | driver 1");
    EXPECT_TRUE(a.entries().empty());
    a.set("linear M=1 N=2 K=3", TunedEntry{KernelConfig().set("tm", 8), 1.5});
    a.save();
    TuningTable b;
    b.open(path.string(), "device B | driver 2");
    EXPECT_TRUE(b.entries().empty());  // another device (or driver version) sees nothing
    b.set("conv2d x", TunedEntry{KernelConfig().set("tco", 16), 2.0});
    b.save();
  }
  TuningTable a;
  a.open(path.string(), "device A | driver 1");
  ASSERT_EQ(a.entries().size(), 1u);
  const TunedEntry* e = a.find("linear M=1 N=2 K=3");
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->config.get("tm", 0), 8);
  EXPECT_DOUBLE_EQ(e->ms, 1.5);
  TuningTable b;
  b.open(path.string(), "device B | driver 2");
  ASSERT_NE(b.find("conv2d x"), nullptr);
  EXPECT_EQ(b.find("conv2d x")->config.get("tco", 0), 16);
  std::filesystem::remove(path);
}

TEST(TuningTable, RejectsFilesThatAreNotTablesByName) {
  const auto path = temp_file("bad.json");
  for (const char* text : {"{not json", "[1, 2]", "{\"format\": 2, \"devices\": {}}",
                           "{\"format\": 1, \"devices\": {\"dev\": {\"linear\": {\"config\": \"tm=x\"}}}}",
                           "{\"format\": 1, \"devices\": {\"dev\": {\"linear\": {\"ms\": 3}}}}"}) {
    std::ofstream(path) << text;
    TuningTable t;
    const std::string err = error_of([&] { t.open(path.string(), "dev"); });
    EXPECT_NE(err.find(path.string()), std::string::npos) << text << ": " << err;
  }
  std::filesystem::remove(path);
}

class TuningTest : public r3::test::VulkanTest {
 protected:
  void SetUp() override {
    VulkanTest::SetUp();
    ASSERT_TRUE(ctx().tuning().path().empty()) << "the test context keeps its table in memory";
  }
  void TearDown() override {
    auto& t = ctx().tuning();
    auto entries = t.entries();
    for (auto& [cls, e] : entries) t.erase(cls);
    t.mode = TuneMode::Cached;
    ops::set_tune_observer({});
    VulkanTest::TearDown();
  }
  // The configuration in the label of the last dispatch ("... [tm=16 tn=8 il=0]").
  static std::string label_config(const CommandStream& cs) {
    const std::string& l = cs.timings().back().label;
    return l.substr(l.rfind('[') + 1, l.size() - l.rfind('[') - 2);
  }
};

TEST_F(TuningTest, LinearUsesTheTableEntryAndMeasuresOnFirstUse) {
  const int64_t M = 17, N = 40, K = 12;
  auto x = r3::test::random_floats(size_t(M * K), 1);
  auto w = r3::test::random_floats(size_t(N * K), 2);
  auto dx = r3::test::upload({M, K}, x);
  auto pw = ops::upload_packed_linear_weight(ctx(), w, N, K);
  std::vector<float> ref(size_t(M * N));
  for (int64_t m = 0; m < M; ++m)
    for (int64_t n = 0; n < N; ++n) {
      double acc = 0;
      for (int64_t k = 0; k < K; ++k) acc += double(x[size_t(m * K + k)]) * w[size_t(n * K + k)];
      ref[size_t(m * N + n)] = float(acc);
    }
  auto run = [&]() {
    auto dy = r3::test::poisoned({M, N});
    CommandStream cs(ctx(), /*profile=*/true);
    ops::record_linear(cs, dx, pw, dy);
    cs.submit_and_wait();
    auto cmp = r3::test::compare(dy.download(), ref);
    EXPECT_TRUE(cmp.within(1e-5)) << cmp.str();
    return label_config(cs);
  };
  const std::string cls = ops::linear_shape_class(M, N, K, DType::F32, true, {});
  // Cached mode, no entry: the built-in default, nothing measured.
  const std::string def = run();
  EXPECT_EQ(ctx().tuning().find(cls), nullptr);
  // An entry set by hand overrides the default.
  ctx().tuning().set(cls, TunedEntry{KernelConfig().set("variant", 0).set("tm", 3).set("tn", 4).set("il", 0), 0});
  EXPECT_EQ(run(), "tm=3 tn=4 il=0");
  // First use: every candidate timed, the fastest stored and used.
  ctx().tuning().erase(cls);
  ctx().tuning().mode = TuneMode::OnFirstUse;
  size_t timed = 0;
  ops::set_tune_observer([&](const std::string& c, const std::vector<ops::CandidateTiming>& t, const KernelConfig&) {
    EXPECT_EQ(c, cls);
    timed = t.size();
    for (auto& ct : t) EXPECT_GE(ct.ms, 0) << ct.config.str() << ": " << ct.error;
  });
  const std::string chosen = run();
  EXPECT_EQ(timed, ops::linear_candidates(ctx().info(), M, N).size());
  const TunedEntry* e = ctx().tuning().find(cls);
  ASSERT_NE(e, nullptr);
  EXPECT_GT(e->ms, 0);
  const auto forced = ops::with_linear_config({}, e->config);
  EXPECT_EQ(chosen, "tm=" + std::to_string(forced.tile_m) + " tn=" + std::to_string(forced.tile_n) +
                        " il=" + std::to_string(forced.interleave));
  // Measured once: a second call uses the entry.
  timed = 0;
  run();
  EXPECT_EQ(timed, 0u);
  (void)def;
}

TEST_F(TuningTest, ConvAndAttentionUseTheTableEntry) {
  // conv2d
  auto dx = r3::test::upload({1, 3, 5, 9}, r3::test::random_floats(135, 3));
  auto dw = r3::test::upload({6, 3, 3, 3}, r3::test::random_floats(162, 4));
  auto dy = r3::test::poisoned({1, 6, 5, 9});
  CommandStream cs(ctx(), /*profile=*/true);
  auto packed = ops::record_pack_conv2d_weight(cs, dw);
  ops::Conv2dParams prm;
  prm.pad = 1;
  ctx().tuning().set(ops::conv2d_shape_class(dx.shape, packed, false, prm),
                     TunedEntry{KernelConfig().set("tco", 8).set("tpx", 4), 0});
  ops::record_conv2d(cs, dx, packed, nullptr, dy, prm);
  cs.submit_and_wait();
  EXPECT_EQ(label_config(cs), "tco=8 tpx=4");
  // attention
  const ops::AttentionParams a = ops::self_attention_params(1, 5, 1, 16);

  auto qkv = r3::test::upload({5, 48}, r3::test::random_floats(240, 5));
  auto out = r3::test::poisoned({5, 16});
  ctx().tuning().set(ops::attention_shape_class(a), TunedEntry{KernelConfig().set("tq", 4).set("kb", 8), 0});
  ops::record_attention(cs, qkv, qkv, qkv, out, a);
  cs.submit_and_wait();
  EXPECT_EQ(label_config(cs), "tq=4 kb=8");
}

}  // namespace
