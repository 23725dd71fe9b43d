// The weight table (model/architecture/weight_schema.h) and the layouts DeviceWeights
// derives from it: the table lists exactly the golden checkpoints' tensors,
// the official full-size parameter counts, a layout and stage for each row;
// packed Conv2d filters match the device packing, are counted in their
// group's bytes, released on eviction and stored float16 under f16; the
// stage runner times every stage of both networks.
#include <gtest/gtest.h>

#include <map>
#include <set>

#include "model/architecture/weight_names.h"
#include "model/architecture/weight_schema.h"
#include "model/checkpoint/checkpoint.h"
#include "model/device_weights.h"
#include "model/golden_io.h"
#include "model/network_from_checkpoint.h"
#include "model/networks.h"
#include "model/random_weights.h"
#include "runtime/ops/conv2d.h"
#include "runtime/ops/conv2d_weight_layout.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

using namespace r3;

namespace {

int64_t numel(const std::vector<int64_t>& shape) {
  int64_t n = 1;
  for (auto d : shape) n *= d;
  return n;
}

int64_t parameters(const std::vector<WeightSpec>& rows) {
  int64_t n = 0;
  for (auto& r : rows) n += numel(r.shape);
  return n;
}

// The official architectures' sizes, as `make-random-checkpoint` counted them before the table existed.
TEST(WeightSchema, OfficialFullSizeParameterCounts) {
  const auto dust3r = weight_schema(ModelDescription::official(ModelDescription::Kind::DUSt3R));
  const auto regist3r = weight_schema(ModelDescription::official(ModelDescription::Kind::Regist3R));
  EXPECT_EQ(parameters(dust3r), 571170440);
  EXPECT_EQ(parameters(regist3r), 820430276);
  std::map<std::string, size_t> stages;
  for (auto& r : regist3r) ++stages[r.stage];
  EXPECT_EQ(stages.size(), 5u);
  for (const char* s : {kStageTargetEncoder, kStageReferenceEncoder, kStageReferenceDecoder, kStageTargetDecoder, kStageHead})
    EXPECT_GT(stages[s], 0u) << s;
  std::set<std::string> dust3r_stages;
  for (auto& r : dust3r) dust3r_stages.insert(r.stage);
  EXPECT_EQ(dust3r_stages, (std::set<std::string>{kStageTargetEncoder, kStageTargetDecoder, kStageHead}));
}

// Each row's layout follows from what reads it: every Linear weight packed
// for the GEMM, every DPT conv filter for the conv kernel, the patch
// embedding and transposed convs in PyTorch layout.
TEST(WeightSchema, LayoutsAndNames) {
  const auto d = ModelDescription::official(ModelDescription::Kind::DUSt3R);
  const auto rows = weight_schema(d);
  std::set<std::string> names;
  int linear = 0, conv = 0;
  for (auto& r : rows) {
    EXPECT_TRUE(names.insert(r.name).second) << "listed twice: " << r.name;
    const bool weight = r.name.ends_with(".weight");
    if (r.layout == WeightLayout::Linear) {
      ++linear;
      EXPECT_TRUE(weight && r.shape.size() == 2) << r.name;
    } else if (r.layout == WeightLayout::Conv2d) {
      ++conv;
      EXPECT_TRUE(weight && r.shape.size() == 4 && r.name.find(".dpt.") != std::string::npos) << r.name;
    } else {
      EXPECT_TRUE(r.shape.size() != 2 || !weight) << r.name << " is a Linear weight";
    }
  }
  // Per block: qkv, proj, fc1, fc2 (+ 4 cross-attention projections in the decoders), and decoder_embed.
  EXPECT_EQ(linear, 24 * 4 + 2 * 12 * 8 + 1);
  // Per DPT head: 4 act_postprocess 1x1, the stride-2 3x3, 4 layer_rn, 4 x (out_conv + 4 RCU convs), 3 head convs.
  EXPECT_EQ(conv, 2 * (5 + 4 + 4 * 5 + 3));
  const DptNames n(keys::kHead1);
  for (const std::string& plain : {keys::weight(n.act_postprocess(0, 1)), keys::weight(n.act_postprocess(1, 1)),
                                   keys::weight(EncoderNames::target().patch_embed)}) {
    auto it = std::find_if(rows.begin(), rows.end(), [&](const WeightSpec& r) { return r.name == plain; });
    ASSERT_NE(it, rows.end()) << plain;
    EXPECT_EQ(it->layout, WeightLayout::Plain) << plain;
  }
  // One stage's rows, in table order.
  const auto enc = weight_schema_stage(d, kStageTargetEncoder);
  ASSERT_FALSE(enc.empty());
  EXPECT_EQ(enc.front().name, "patch_embed.proj.weight");
  EXPECT_EQ(enc.back().name, "enc_norm.bias");
  for (auto& r : enc) EXPECT_EQ(r.part, "encoder");
}

// On every golden model: the table names exactly the checkpoint's tensors
// (less the extras the networks never read and the second name of each
// aliased DPT pair), with their shapes, and counts the same parameters.
class WeightSchemaGolden : public ::testing::TestWithParam<std::string> {};

TEST_P(WeightSchemaGolden, ListsTheCheckpointTensors) {
  R3_REQUIRE_GOLDEN(dir, GetParam());
  const Checkpoint c = load_checkpoint(dir + "/model.pth");
  const auto rows = weight_schema(c.desc);
  std::set<std::string> listed;
  for (auto& r : rows) {
    listed.insert(r.name);
    ASSERT_TRUE(c.has(r.name)) << r.name;
    EXPECT_EQ(c.weight(r.name).shape, r.shape) << r.name;
  }
  for (auto& [key, t] : c.weights) {
    if (listed.count(key) || listed.count(dpt_alias_of(key))) continue;
    // Extras the official models carry but never read.
    EXPECT_TRUE(key == "mask_token" || key.starts_with("prediction_head.")) << "not in the table: " << key;
  }
  EXPECT_EQ(parameters(rows), c.desc.param_count);
}

INSTANTIATE_TEST_SUITE_P(Cases, WeightSchemaGolden,
                         ::testing::Values("regist3r_tiny", "regist3r_realhead_fp16", "dust3r_tiny", "dust3r_tiny_linear"));

class WeightLayoutsTest : public r3::test::VulkanTest {
 protected:
  void TearDown() override {
    ctx().set_memory_limit(0);
    VulkanTest::TearDown();
  }
  // A conv filter [O, C, k, k] under `key`, kept in `tensors`.
  void add_filter(const std::string& key, std::vector<int64_t> shape, uint32_t seed) {
    values[key] = r3::test::random_floats(size_t(numel(shape)), seed);
    tensors[key] = HostTensor::from_floats(shape, values[key]);
  }
  WeightLookup lookup() {
    return [this](const std::string& key) -> const HostTensor& { return tensors.at(key); };
  }
  WeightSpec conv_row(const std::string& stage, const std::string& key) {
    return {key, tensors.at(key).shape, stage, WeightLayout::Conv2d, "test"};
  }
  std::map<std::string, HostTensor> tensors;
  std::map<std::string, std::vector<float>> values;
};

// The host packing DeviceWeights uses gives the bytes of the device packing
// (record_pack_conv2d_weight), padding included, for odd channel counts too.
TEST_F(WeightLayoutsTest, HostConvPackingMatchesTheDevicePacking) {
  for (auto shape : {std::vector<int64_t>{5, 7, 3, 3}, {20, 8, 1, 1}, {4, 128, 1, 1}, {16, 3, 2, 3}}) {
    add_filter("f", shape, 3);
    std::vector<float> host(size_t(ops::conv2d_packed_size(shape[0], shape[1], shape[2], shape[3])), -1.f);
    ops::pack_conv2d_weight_into(values["f"].data(), shape[0], shape[1], shape[2], shape[3], host.data());
    CommandStream cs(ctx());
    auto w = r3::test::upload(shape, values["f"]);
    auto packed = ops::record_pack_conv2d_weight(cs, w);
    cs.submit_and_wait();
    EXPECT_EQ(packed.packed.shape, ops::conv2d_packed_shape(shape[0], shape[1], shape[2], shape[3]));
    EXPECT_EQ(packed.packed.download(), host) << shape_string(shape);
    // Float16: the same layout, rounded to nearest even.
    std::vector<uint16_t> half(host.size());
    ops::pack_conv2d_weight_to_f16(values["f"].data(), shape[0], shape[1], shape[2], shape[3], half.data());
    for (size_t i = 0; i < host.size(); ++i) ASSERT_EQ(half[i], float_to_half(host[i])) << i;
  }
}

// Packed filters are counted in the group's bytes, evicted with it (the
// device memory comes back), and take half the bytes under f16; a conv run
// on them matches the PyTorch-layout path.
TEST_F(WeightLayoutsTest, ConvFiltersBelongToTheirGroup) {
  add_filter("head.a.weight", {64, 32, 3, 3}, 1);  // 73 728 floats packed, a multiple of the alignment
  add_filter("head.b.weight", {16, 64, 1, 1}, 2);
  tensors["head.b.bias"] = HostTensor::from_floats({16}, r3::test::random_floats(16, 4));
  add_filter("other.weight", {32, 32, 1, 1}, 5);
  DeviceWeights w32(ctx(), lookup(), WeightStorage::F32), w16(ctx(), lookup(), WeightStorage::F16);
  for (auto* w : {&w32, &w16}) {
    w->add({conv_row("head", "head.a.weight"), conv_row("head", "head.b.weight"),
            {"head.b.bias", {16}, "head", WeightLayout::Plain, "test"}});
    w->add({conv_row("other", "other.weight")});
  }
  const size_t a32 = size_t(ops::conv2d_packed_size(64, 32, 3, 3)) * 4, b32 = size_t(ops::conv2d_packed_size(16, 64, 1, 1)) * 4;
  EXPECT_EQ(w32.group_bytes("head"), a32 + b32 + 256);  // the bias takes one aligned range
  EXPECT_EQ(w16.group_bytes("head"), a32 / 2 + b32 / 2 + 256);

  // Device allocations round sizes up a little: compare within 1 KiB.
  const double before = double(ctx().allocated_bytes());
  w16.require({"head"}, 0);
  EXPECT_NEAR(double(ctx().allocated_bytes()) - before, double(w16.group_bytes("head")), 1024);
  EXPECT_EQ(w16.resident_bytes(), w16.group_bytes("head"));
  const auto& a = w16.conv2d("head.a.weight");
  EXPECT_EQ(a.packed.dtype, DType::F16);
  EXPECT_EQ(a.packed.shape, ops::conv2d_packed_shape(64, 32, 3, 3));
  EXPECT_EQ((std::vector<int64_t>{a.cout, a.cin, a.kh, a.kw}), (std::vector<int64_t>{64, 32, 3, 3}));
  EXPECT_THROW(w16.get("head.a.weight"), Error);  // a filter lives packed only
  EXPECT_THROW(w16.conv2d("other.weight"), Error);  // not resident

  // f16 filters through the conv kernel: as the float32 kernel on the rounded values.
  {
    w32.require({"head"}, 0);
    auto x = r3::test::upload({1, 64, 5, 6}, r3::test::random_floats(64 * 30, 9));
    auto y16 = r3::test::poisoned({1, 16, 5, 6}), y32 = r3::test::poisoned({1, 16, 5, 6});
    auto rounded = values["head.b.weight"];
    for (auto& v : rounded) v = half_to_float(float_to_half(v));
    auto raw = r3::test::upload({16, 64, 1, 1}, rounded);
    CommandStream cs(ctx());
    ops::record_conv2d(cs, x, w16.conv2d("head.b.weight"), &w16.get("head.b.bias"), y16);
    ops::record_conv2d(cs, x, raw, &w32.get("head.b.bias"), y32);
    cs.submit_and_wait();
    auto cmp = r3::test::compare(y16.download(), y32.download());
    EXPECT_TRUE(cmp.within(1e-6)) << cmp.str();
    w32.release_all();
  }

  w16.release_all();
  EXPECT_THROW(w16.conv2d("head.a.weight"), Error);
  EXPECT_EQ(w16.resident_bytes(), 0u);
  EXPECT_NEAR(double(ctx().allocated_bytes()), before, 1024);  // the packed filters went with their group
}

// A row whose shape cannot take its layout is refused before any upload.
TEST_F(WeightLayoutsTest, RefusesALayoutTheShapeCannotTake) {
  tensors["fc.weight"] = HostTensor::from_floats({4, 4}, std::vector<float>(16, 1.f));
  DeviceWeights w(ctx(), lookup());
  EXPECT_THROW(w.add({{"fc.weight", {4, 4}, "s", WeightLayout::Conv2d, "test"}}), Error);
}

// A DPT network's weights, conv filters included, are all DeviceWeights'
// (the workspace holds activations only), and the stage runner times every
// stage of a forward pass.
TEST_F(WeightLayoutsTest, NetworkWeightsAndStages) {
  R3_REQUIRE_GOLDEN(dir, "regist3r_tiny");
  auto model = load_model(dir + "/model.pth");
  auto inputs = SafetensorsFile::open(dir + "/inputs.safetensors");
  auto net = make_network(ctx(), model.config, model.lookup());
  size_t expected = 0;
  for (auto& r : weight_schema(model.config)) {
    int64_t n = numel(r.shape);
    if (r.layout == WeightLayout::Conv2d) n = ops::conv2d_packed_size(r.shape[0], r.shape[1], r.shape[2], r.shape[3]);
    if (r.layout == WeightLayout::Linear) n = ops::linear_packed_size(r.shape[0], r.shape[1]);
    expected += (size_t(n) * 4 + 255) / 256 * 256;
  }
  EXPECT_EQ(net->weight_bytes(), expected);
  net->set_stage_timing(true);
  const size_t before = ctx().allocated_bytes();
  run_forward(*net, inputs, false);
  std::set<std::string> timed;
  for (auto& [stage, ms] : net->stage_ms()) timed.insert(stage);
  EXPECT_EQ(timed, (std::set<std::string>{"target encoder", "reference encoder", "reference decoder", "target decoder",
                                          "head"}));
  EXPECT_GT(net->weights().resident_bytes(), 0u);
  net->release_device_memory();
  EXPECT_EQ(ctx().allocated_bytes(), before);
}

// DUSt3R's stages: the shared encoder, both decoders, both heads.
TEST_F(WeightLayoutsTest, Dust3rStages) {
  R3_REQUIRE_GOLDEN(dir, "dust3r_tiny");
  auto model = load_model(dir + "/model.pth");
  auto inputs = SafetensorsFile::open(dir + "/inputs.safetensors");
  auto net = make_network(ctx(), model.config, model.lookup());
  net->set_stage_timing(true);
  run_forward(*net, inputs, false);
  std::set<std::string> timed;
  for (auto& [stage, ms] : net->stage_ms()) timed.insert(stage);
  EXPECT_EQ(timed, (std::set<std::string>{"target encoder", "decoders", "heads"}));
  EXPECT_EQ(net->weights().groups(), (std::vector<std::string>{kStageHead, kStageTargetDecoder, kStageTargetEncoder}));
}

}  // namespace
