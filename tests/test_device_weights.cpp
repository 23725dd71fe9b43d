// DeviceWeights: what is stored on the device in each storage mode (packed
// Linear layout, float16 for weight matrices and filters only), residency
// groups under a small memory limit, and the out-of-memory error.
#include <gtest/gtest.h>

#include <map>

#include "model/device_weights.h"
#include "model/networks.h"
#include "model/random_weights.h"
#include "model/workspace.h"
#include "runtime/ops/linear.h"
#include "tests/support/tiny_networks.h"
#include "tests/support/vulkan_env.h"

using namespace r3;

namespace {

std::vector<uint16_t> halves_of(const std::vector<float>& v) {
  std::vector<uint16_t> h(v.size());
  for (size_t i = 0; i < v.size(); ++i) h[i] = float_to_half(v[i]);
  return h;
}

std::vector<float> rounded_to_half(const std::vector<float>& v) {
  std::vector<float> r;
  for (uint16_t h : halves_of(v)) r.push_back(half_to_float(h));
  return r;
}

class DeviceWeightsTest : public r3::test::VulkanTest {
 protected:
  void SetUp() override {
    VulkanTest::SetUp();
    add("enc.fc.weight", {5, 7}, 1);        // Linear [out, in]: packed
    add("enc.fc.bias", {5}, 2);
    add("enc.norm.weight", {7}, 3);         // 1-D weight: stays fp32
    add("head.conv.weight", {4, 3, 3, 3}, 4);  // filter: f16 in f16 mode
    add("head.pos_embed", {1, 6, 7}, 5);    // not a ".weight": stays fp32
    auto v = r3::test::random_floats(3 * 6, 6);
    half_source = v;
    auto h = halves_of(v);
    tensors["head.proj.weight"] = HostTensor::from_vector(DType::F16, {3, 6}, h);  // an fp16 checkpoint tensor
    values["head.proj.weight"] = rounded_to_half(v);
  }
  void TearDown() override {
    ctx().set_memory_limit(0);
    VulkanTest::TearDown();
  }
  void add(const std::string& key, std::vector<int64_t> shape, uint32_t seed) {
    int64_t n = 1;
    for (auto d : shape) n *= d;
    auto v = r3::test::random_floats(size_t(n), seed);
    values[key] = v;
    tensors[key] = HostTensor::from_floats(shape, v);
  }
  WeightLookup lookup() {
    return [this](const std::string& key) -> const HostTensor& {
      auto it = tensors.find(key);
      if (it == tensors.end()) throw Error("no tensor '" + key + "'");
      return it->second;
    };
  }
  struct Row {
    std::string name;
    WeightLayout layout = WeightLayout::Plain;
  };
  // Weight-table rows of one stage with the shapes of the tensors above.
  std::vector<WeightSpec> specs(const std::string& stage, const std::vector<Row>& rows) {
    std::vector<WeightSpec> v;
    for (auto& r : rows) v.push_back({r.name, tensors.at(r.name).shape, stage, r.layout, "test"});
    return v;
  }
  std::map<std::string, HostTensor> tensors;
  std::map<std::string, std::vector<float>> values;
  std::vector<float> half_source;
};

TEST_F(DeviceWeightsTest, Float32StorageIsExact) {
  DeviceWeights w(ctx(), lookup(), WeightStorage::F32);
  w.add(specs("encoder", {{"enc.fc.weight", WeightLayout::Linear}, {"enc.fc.bias"}, {"enc.norm.weight"}}));
  w.add(specs("head", {{"head.conv.weight"}, {"head.pos_embed"}, {"head.proj.weight", WeightLayout::Linear}}));
  w.require_all();
  const auto& fc = w.linear("enc.fc.weight");
  EXPECT_EQ(fc.packed.dtype, DType::F32);
  EXPECT_EQ(ops::unpack_linear_weight(fc.packed.download(), 5, 7), values["enc.fc.weight"]);
  for (const char* k : {"enc.fc.bias", "enc.norm.weight", "head.conv.weight", "head.pos_embed"}) {
    EXPECT_EQ(w.get(k).dtype, DType::F32) << k;
    EXPECT_EQ(w.get(k).download(), values[k]) << k;
  }
  EXPECT_EQ(ops::unpack_linear_weight(w.linear("head.proj.weight").packed.download(), 3, 6), values["head.proj.weight"]);
  EXPECT_THROW(w.get("enc.fc.weight"), Error);  // a Linear weight lives packed only
}

TEST_F(DeviceWeightsTest, Float16StorageForMatricesAndFilters) {
  DeviceWeights w32(ctx(), lookup(), WeightStorage::F32), w16(ctx(), lookup(), WeightStorage::F16);
  for (auto* w : {&w32, &w16}) {
    w->add(specs("encoder", {{"enc.fc.weight", WeightLayout::Linear}, {"enc.fc.bias"}, {"enc.norm.weight"}}));
    w->add(specs("head", {{"head.conv.weight"}, {"head.pos_embed"}, {"head.proj.weight", WeightLayout::Linear}}));
  }
  EXPECT_LT(w16.total_bytes(), w32.total_bytes());
  w16.require_all();
  const auto& fc = w16.linear("enc.fc.weight");
  EXPECT_EQ(fc.packed.dtype, DType::F16);
  // Rounded to nearest even, packed the same way.
  EXPECT_EQ(ops::unpack_linear_weight(fc.packed.download(), 5, 7), rounded_to_half(values["enc.fc.weight"]));
  EXPECT_NE(ops::unpack_linear_weight(fc.packed.download(), 5, 7), values["enc.fc.weight"]);
  EXPECT_EQ(w16.get("head.conv.weight").dtype, DType::F16);
  EXPECT_EQ(w16.get("head.conv.weight").download(), rounded_to_half(values["head.conv.weight"]));
  for (const char* k : {"enc.fc.bias", "enc.norm.weight", "head.pos_embed"}) {
    EXPECT_EQ(w16.get(k).dtype, DType::F32) << k;
    EXPECT_EQ(w16.get(k).download(), values[k]) << k;
  }
  // An fp16 checkpoint tensor keeps its exact bits.
  std::vector<uint16_t> raw(size_t(ops::linear_packed_size(3, 6)));
  const auto& proj = w16.linear("head.proj.weight");
  proj.packed.buffer->download(raw.data(), raw.size() * 2, proj.packed.offset);
  std::vector<uint16_t> expect(raw.size());
  ops::pack_linear_weight_into(halves_of(half_source).data(), 3, 6, expect.data());
  EXPECT_EQ(raw, expect);
}

TEST_F(DeviceWeightsTest, ParsesStorageNames) {
  EXPECT_EQ(parse_weight_storage("f32", ctx()), WeightStorage::F32);
  EXPECT_EQ(parse_weight_storage("auto", ctx()),
            ctx().info().f16_texel_buffers ? WeightStorage::F16 : WeightStorage::F32);
  try {
    parse_weight_storage("fp8", ctx());
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'fp8'"), std::string::npos) << e.what();
  }
}

// Two groups of ~1 MiB each under a limit that holds one at a time: stages
// take turns (evicting the other), and a group that can never fit is an
// error naming the stage, its bytes and what would help.
TEST_F(DeviceWeightsTest, StagesTakeTurnsUnderAMemoryLimitAndOverflowIsNamed) {
  tensors.clear();
  add("a.fc.weight", {512, 512}, 7);  // 1 MiB fp32
  add("b.fc.weight", {512, 512}, 8);
  add("big.fc.weight", {2048, 1024}, 9);  // 8 MiB fp32
  DeviceWeights w(ctx(), lookup(), WeightStorage::F32);
  w.add(specs("stage a", {{"a.fc.weight", WeightLayout::Linear}}));
  w.add(specs("stage b", {{"b.fc.weight", WeightLayout::Linear}}));
  w.add(specs("stage big", {{"big.fc.weight", WeightLayout::Linear}}));
  ctx().set_memory_limit(ctx().allocated_bytes() + (size_t(3) << 20) / 2 + (size_t(1) << 20));
  w.require({"stage a"}, size_t(1) << 20);
  w.require({"stage b"}, size_t(1) << 20);
  EXPECT_THROW(w.linear("a.fc.weight"), Error);  // evicted
  EXPECT_EQ(ops::unpack_linear_weight(w.linear("b.fc.weight").packed.download(), 512, 512), values["b.fc.weight"]);
  w.require({"stage a"}, size_t(1) << 20);
  EXPECT_EQ(ops::unpack_linear_weight(w.linear("a.fc.weight").packed.download(), 512, 512), values["a.fc.weight"]);
  EXPECT_EQ(w.upload_count(), 3u);
  try {
    w.require({"stage big"}, 0);
    FAIL() << "no error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("stage 'stage big' needs 8 MiB"), std::string::npos) << m;
    EXPECT_NE(m.find("float16 weights"), std::string::npos) << m;
    EXPECT_EQ(m.find("--"), std::string::npos) << "the library names no flags: " << m;
  }
  EXPECT_THROW(w.linear("big.fc.weight"), Error);  // nothing half-resident
}

}  // namespace

namespace {

// A whole network under a memory limit that holds its weights but not its
// activations: the error names the stage and the tensor and suggests options.
TEST_F(DeviceWeightsTest, NetworkOutOfMemoryNamesTheStage) {
  const ModelDescription cfg = r3::test::tiny_description(ModelDescription::Kind::Regist3R);
  RandomWeights random(cfg);
  Regist3RNetwork net(ctx(), cfg, random.lookup());
  auto inputs = [](int64_t H, int64_t W) {
    return std::vector<HostTensor>{
        HostTensor::from_floats({1, 3, H, W}, r3::test::random_floats(size_t(3 * H * W), 1)),
        HostTensor::from_floats({1, H, W, 3}, r3::test::random_floats(size_t(3 * H * W), 2)),
        HostTensor::from_floats({1, H, W}, std::vector<float>(size_t(H * W), 0.5f))};
  };
  auto small = inputs(64, 64), large = inputs(128, 128);
  net.forward(small[0], small[1], small[2], small[0]);  // weights and a small workspace resident
  // Room for the larger inputs (10 floats per pixel) but not for the larger activations.
  ctx().set_memory_limit(ctx().allocated_bytes() + 10 * 4 * 128 * 128 + (size_t(64) << 10));
  try {
    net.forward(large[0], large[1], large[2], large[0]);
    FAIL() << "no error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("stage '"), std::string::npos) << m;
    EXPECT_NE(m.find("activations"), std::string::npos) << m;
    std::printf("[ message  ] %s\n", m.c_str());
    EXPECT_NE(m.find("smaller batch"), std::string::npos) << m;
    EXPECT_EQ(m.find("--"), std::string::npos) << "the library names no flags: " << m;
  }
  ctx().set_memory_limit(0);
  auto out = net.forward(large[0], large[1], large[2], large[0]);  // recovers once memory is there
  EXPECT_EQ(out.at("pts3d").shape, (std::vector<int64_t>{1, 128, 128, 3}));
}

}  // namespace

namespace {

// An activation that does not fit pushes out weights the current stage does
// not use (least recently used first) and is retried; when nothing is left
// to free it fails with the stage's name, leaving the workspace usable.
TEST_F(DeviceWeightsTest, ActivationsEvictWeightsOutsideTheStage) {
  tensors.clear();
  add("a.fc.weight", {512, 512}, 7);  // 1 MiB fp32 each
  add("b.fc.weight", {512, 512}, 8);
  DeviceWeights w(ctx(), lookup(), WeightStorage::F32);
  w.add(specs("stage a", {{"a.fc.weight", WeightLayout::Linear}}));
  w.add(specs("stage b", {{"b.fc.weight", WeightLayout::Linear}}));
  w.require_all();
  Workspace ws(ctx());
  ws.set_stage("stage b");
  ws.set_reclaimer([&w] { return w.evict_lru_except({"stage b"}); });
  ctx().set_memory_limit(ctx().allocated_bytes() + (size_t(1) << 19));
  auto t = ws.get("x", {512, 512});  // 1 MiB: fits only once stage a is gone
  EXPECT_EQ(t.numel(), 512 * 512);
  EXPECT_THROW(w.linear("a.fc.weight"), Error);
  EXPECT_EQ(ops::unpack_linear_weight(w.linear("b.fc.weight").packed.download(), 512, 512), values["b.fc.weight"]);
  try {
    ws.get("y", {1024, 1024});
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("stage 'stage b'"), std::string::npos) << e.what();
  }
  EXPECT_EQ(ws.get("x", {512, 512}).buffer, t.buffer);  // still there
}

}  // namespace
