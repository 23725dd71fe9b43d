// Loading real checkpoints: the golden .pth files, their Hugging Face copies,
// conversions, aliases and validation messages.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "model/checkpoint/checkpoint.h"
#include "model/checkpoint/pth_file.h"
#include "model/checkpoint/safetensors.h"
#include "tests/checkpoint_fixtures.h"
#include "tests/support/golden.h"

using namespace r3;
namespace fs = std::filesystem;

namespace {

const char* kCases[] = {"regist3r_tiny", "regist3r_tiny_portrait_b2", "regist3r_realhead_fp16", "dust3r_tiny",
                        "dust3r_tiny_linear"};

nlohmann::json read_json(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

bool same_bytes(const HostTensor& a, const HostTensor& b) {
  return a.dtype == b.dtype && a.shape == b.shape && a.nbytes == b.nbytes &&
         (a.nbytes == 0 || std::memcmp(a.data, b.data, a.nbytes) == 0);
}

void expect_same_weights(const Checkpoint& a, const Checkpoint& b) {
  for (const WeightSpec& s : weight_schema(a.desc)) {
    SCOPED_TRACE(s.name);
    ASSERT_TRUE(same_bytes(a.weight(s.name), b.weight(s.name)));
  }
}

}  // namespace

TEST(Checkpoint, GoldenPthMatchesCaseJson) {
  for (const char* name : kCases) {
    SCOPED_TRACE(name);
    R3_REQUIRE_GOLDEN(dir, name);
    const auto cj = read_json(dir + "/case.json");
    const Checkpoint c = load_checkpoint(dir + "/model.pth");
    EXPECT_EQ(c.format, "pth");
    EXPECT_EQ(c.constructor, cj["config"].get<std::string>());
    EXPECT_EQ(c.desc.kind, cj["model"] == "regist3r" ? ModelDescription::Kind::Regist3R : ModelDescription::Kind::DUSt3R);
    EXPECT_EQ(c.desc.head_type, c.constructor.find("head_type='dpt'") != std::string::npos
                                    ? ModelDescription::HeadType::Dpt
                                    : ModelDescription::HeadType::Linear);
    // Dims from the constructor string.
    EXPECT_EQ(c.desc.enc_depth, 4);
    EXPECT_EQ(c.desc.dec_depth, 10);
    EXPECT_EQ(c.desc.enc_embed_dim, 96);
    EXPECT_EQ(c.desc.dec_embed_dim, 64);
    EXPECT_EQ(c.desc.enc_num_heads, 4);
    EXPECT_EQ(c.desc.dec_num_heads, 4);
    EXPECT_EQ(c.desc.rope_base, 100.0f);
    EXPECT_EQ(c.desc.depth_mode, "exp");
    EXPECT_TRUE(std::isinf(c.desc.depth_min) && c.desc.depth_min < 0);
    EXPECT_EQ(c.desc.conf_min, 1.0);
    if (c.desc.head_type == ModelDescription::HeadType::Dpt) {
      int feature = 256, last = 128;
      std::array<int, 4> layers{96, 192, 384, 768};
      if (cj["dpt_dims"].is_object()) {
        feature = cj["dpt_dims"]["feature_dim"];
        last = cj["dpt_dims"]["last_dim"];
        layers = cj["dpt_dims"]["layer_dims"].get<std::array<int, 4>>();
      }
      EXPECT_EQ(c.desc.dpt_feature_dim, feature);
      EXPECT_EQ(c.desc.dpt_last_dim, last);
      EXPECT_EQ(c.desc.dpt_layer_dims, layers);
      EXPECT_EQ(c.desc.dpt_hooks(), (std::array<int, 4>{0, 5, 7, 10}));
    }
    if (c.desc.kind == ModelDescription::Kind::Regist3R) {
      EXPECT_EQ(c.desc.ref_in_channels, 7);
    }
    const DType want = cj["weights_fp16"].get<bool>() ? DType::F16 : DType::F32;
    for (const WeightSpec& s : weight_schema(c.desc)) ASSERT_EQ(c.weight(s.name).dtype, want) << s.name;
    int64_t total = 0;
    for (auto& [part, n] : c.desc.part_params) total += n;
    EXPECT_EQ(total, c.desc.param_count);
  }
}

TEST(Checkpoint, HuggingFaceCopiesAreBitIdentical) {
  for (const char* name : {"dust3r_tiny", "dust3r_tiny_linear"}) {
    SCOPED_TRACE(name);
    R3_REQUIRE_GOLDEN(dir, name);
    const Checkpoint pth = load_checkpoint(dir + "/model.pth");
    const Checkpoint folder = load_checkpoint(dir + "/hf");
    const Checkpoint file = load_checkpoint(dir + "/hf/model.safetensors");  // config.json found beside it
    EXPECT_EQ(folder.format, "hf");
    EXPECT_EQ(folder.desc, pth.desc);
    EXPECT_EQ(file.desc, pth.desc);
    expect_same_weights(pth, folder);
    expect_same_weights(pth, file);
  }
}

TEST(Checkpoint, SharedStorageAliases) {
  R3_REQUIRE_GOLDEN(dir, "regist3r_tiny");
  const Checkpoint c = load_checkpoint(dir + "/model.pth");
  for (int k = 1; k <= 4; ++k) {
    const auto& a = c.weight("downstream_head.dpt.scratch.layer" + std::to_string(k) + "_rn.weight");
    const auto& b = c.weight("downstream_head.dpt.scratch.layer_rn." + std::to_string(k - 1) + ".weight");
    EXPECT_EQ(a.data, b.data) << "torch stores both names on one storage; they must stay one view";
  }
  EXPECT_THROW(c.weight("downstream_head.dpt.scratch.layer5_rn.weight"), Error);
}

TEST(Checkpoint, ConvertRoundTripAndFp16) {
  R3_REQUIRE_GOLDEN(dir, "dust3r_tiny");
  const std::string tmp = test::scratch_dir("convert");
  const Checkpoint pth = load_checkpoint(dir + "/model.pth");
  save_checkpoint_safetensors(pth, tmp + "/a.safetensors", false);
  const Checkpoint back = load_checkpoint(tmp + "/a.safetensors");  // no config.json beside it
  EXPECT_EQ(back.desc, pth.desc);
  EXPECT_EQ(back.constructor, pth.constructor);
  expect_same_weights(pth, back);
  // One name of each aliased pair is written, the other resolves on load.
  const auto f = SafetensorsFile::open(tmp + "/a.safetensors");
  EXPECT_TRUE(f.has("downstream_head1.dpt.scratch.layer1_rn.weight"));
  EXPECT_FALSE(f.has("downstream_head1.dpt.scratch.layer_rn.0.weight"));
  EXPECT_TRUE(back.has("downstream_head1.dpt.scratch.layer_rn.0.weight"));

  save_checkpoint_safetensors(pth, tmp + "/h.safetensors", true);
  const Checkpoint half = load_checkpoint(tmp + "/h.safetensors");
  EXPECT_EQ(half.desc, pth.desc);
  for (const WeightSpec& s : weight_schema(pth.desc)) {
    const auto& h = half.weight(s.name);
    ASSERT_EQ(h.dtype, DType::F16) << s.name;
    const auto ref = pth.weight(s.name).to_float();
    const auto got = h.to_float();
    ASSERT_EQ(got.size(), ref.size());
    for (size_t i = 0; i < ref.size(); ++i) ASSERT_EQ(got[i], half_to_float(float_to_half(ref[i]))) << s.name << " " << i;
  }
  fs::remove_all(tmp);
}

TEST(Checkpoint, RealheadFp16LoadsAsHalfViews) {
  R3_REQUIRE_GOLDEN(dir, "regist3r_realhead_fp16");
  const Checkpoint c = load_checkpoint(dir + "/model.pth");
  const auto& w = c.weight("downstream_head.dpt.head.4.weight");
  EXPECT_EQ(w.dtype, DType::F16);
  EXPECT_EQ(w.shape, (std::vector<int64_t>{4, 128, 1, 1}));
  // A view into the mapped zip: 64-byte aligned as torch writes storages.
  EXPECT_EQ(reinterpret_cast<uintptr_t>(w.data) % 64, 0u);
  for (float v : w.to_float()) ASSERT_TRUE(std::isfinite(v));
}

TEST(Checkpoint, SyntheticPthRoundTrip) {
  const std::string tmp = test::scratch_dir("synthetic");
  for (bool regist3r : {false, true}) {
    for (const char* head : {"linear", "dpt"}) {
      SCOPED_TRACE(std::string(regist3r ? "regist3r " : "dust3r ") + head);
      const std::string ctor = test::tiny_constructor(regist3r, head);
      const auto w = test::tiny_weights(ctor);
      const std::string path = test::write_tiny_pth(tmp, regist3r, head);
      const Checkpoint c = load_checkpoint(path);
      EXPECT_EQ(c.constructor, ctor);
      for (auto& [k, t] : w) ASSERT_TRUE(same_bytes(c.weight(k), t)) << k;
      if (std::string(head) == "dpt") {
        EXPECT_EQ(c.desc.dpt_feature_dim, 8);
        EXPECT_EQ(c.desc.dpt_layer_dims, (std::array<int, 4>{4, 8, 12, 16}));
      }
    }
  }
  fs::remove_all(tmp);
}

TEST(Checkpoint, OnlyTheModelEntryIsWeights) {
  const std::string tmp = test::scratch_dir("entries");
  const std::string ctor = test::tiny_constructor(false);
  auto w = test::tiny_weights(ctor);
  // A training checkpoint: optimizer state with tensors and ints beside the model.
  PickleEmitter p;
  p.proto(2).empty_dict().mark();
  p.str("optimizer").empty_dict().str("state").empty_dict().str("lr").real(1e-4).setitem().setitem();
  p.str("model").global("collections", "OrderedDict").empty_tuple().reduce().mark();
  for (size_t i = 0; i < w.size(); ++i)
    test::emit_tensor_item(p, w[i].first, std::to_string(i), w[i].second.numel(), 0, w[i].second.shape);
  p.setitems();
  p.str("args").global("argparse", "Namespace").empty_tuple().newobj().empty_dict().str("model").str(ctor).setitem().build();
  p.str("epoch").integer(7).str("scaler").empty_dict().setitems().stop();
  const std::string path = tmp + "/train.pth";
  {
    ZipWriter z(path);
    z.add("ckpt/data.pkl", std::span<const std::byte>(p.bytes));
    for (size_t i = 0; i < w.size(); ++i) z.add("ckpt/data/" + std::to_string(i), std::span(w[i].second.data, w[i].second.nbytes));
    z.add("ckpt/version", std::string("3\n"));
    z.finish();
  }
  const PthContents pc = read_pth(path);
  EXPECT_EQ(pc.archive_name, "ckpt");
  EXPECT_EQ(pc.top_level_keys, (std::vector<std::string>{"optimizer", "model", "args", "epoch", "scaler"}));
  EXPECT_EQ(pc.weights.size(), w.size());
  const Checkpoint c = load_checkpoint(path);
  EXPECT_EQ(c.weights.size(), w.size());  // nothing from optimizer or scaler
  EXPECT_EQ(c.constructor, ctor);
  fs::remove_all(tmp);
}

TEST(Checkpoint, ValidationNamesKeyAndShapes) {
  const std::string ctor = test::tiny_constructor(true);
  auto w = test::tiny_weights(ctor);
  auto as_map = [](auto v) { return WeightMap(v.begin(), v.end()); };
  // Missing tensor.
  {
    auto m = as_map(w);
    m.erase("dec_blocks.0.cross_attn.projk.weight");
    try {
      assemble_checkpoint(parse_constructor(ctor), ctor, m, "x", "memory");
      FAIL() << "a missing tensor must be refused";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("missing tensor 'dec_blocks.0.cross_attn.projk.weight'"), std::string::npos) << e.what();
    }
  }
  // Wrong shape: both shapes in the message.
  {
    auto m = as_map(w);
    m["enc_blocks.0.mlp.fc1.weight"] = HostTensor::from_floats({64, 32}, std::vector<float>(64 * 32));
    try {
      assemble_checkpoint(parse_constructor(ctor), ctor, m, "x", "memory");
      FAIL() << "a wrong shape must be refused";
    } catch (const Error& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find("'enc_blocks.0.mlp.fc1.weight' has shape [64, 32]"), std::string::npos) << msg;
      EXPECT_NE(msg.find("needs [128, 32]"), std::string::npos) << msg;
    }
  }
  // Extra keys are fine.
  {
    auto m = as_map(w);
    m["prediction_head.weight"] = HostTensor::from_floats({2}, {1, 2});
    EXPECT_NO_THROW(assemble_checkpoint(parse_constructor(ctor), ctor, m, "x", "memory"));
  }
  // MASt3R is recognised and refused clearly.
  try {
    const std::string mast3r = "AsymmetricMASt3R(pos_embed='RoPE100', head_type='catmlp+dpt', two_confs=True)";
    assemble_checkpoint(parse_constructor(mast3r), mast3r, as_map(w), "x", "memory");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("AsymmetricMASt3R"), std::string::npos);
  }
}

TEST(Checkpoint, DecBlocks2DefaultsToDecBlocks) {
  // AsymmetricCroCo3DStereo.load_state_dict copies dec_blocks into dec_blocks2 when absent.
  const std::string ctor = test::tiny_constructor(false);
  WeightMap m;
  for (auto& [k, t] : test::tiny_weights(ctor))
    if (k.rfind("dec_blocks2.", 0) != 0) m.emplace(k, t);
  const Checkpoint c = assemble_checkpoint(parse_constructor(ctor), ctor, m, "x", "memory");
  EXPECT_EQ(c.weight("dec_blocks2.0.attn.qkv.weight").data, c.weight("dec_blocks.0.attn.qkv.weight").data);
}

TEST(Checkpoint, StorageOffsetsAndStrides) {
  const std::string tmp = test::scratch_dir("strides");
  std::vector<float> storage(24);
  for (int i = 0; i < 24; ++i) storage[size_t(i)] = float(i);
  PickleEmitter p;
  p.proto(2).empty_dict().mark().str("model").global("collections", "OrderedDict").empty_tuple().reduce().mark();
  test::emit_tensor_item(p, "offset", "0", 24, 4, {2, 3});
  test::emit_tensor_item(p, "transposed", "0", 24, 0, {3, 2}, {1, 3});
  test::emit_tensor_item(p, "every_other", "0", 24, 1, {4}, {2});
  test::emit_tensor_item(p, "broadcast_row", "0", 24, 0, {1, 5}, {99, 1});  // stride of a size-1 dim is irrelevant
  p.setitems().setitems().stop();
  const std::string path = tmp + "/s.pth";
  {
    ZipWriter z(path);
    z.add("archive/data.pkl", std::span<const std::byte>(p.bytes));
    z.add("archive/data/0", std::span(reinterpret_cast<const std::byte*>(storage.data()), storage.size() * 4));
    z.finish();
  }
  const PthContents c = read_pth(path);
  EXPECT_EQ(c.weights.at("offset").to_float(), (std::vector<float>{4, 5, 6, 7, 8, 9}));
  EXPECT_EQ(c.weights.at("transposed").to_float(), (std::vector<float>{0, 3, 1, 4, 2, 5}));
  EXPECT_EQ(c.weights.at("every_other").to_float(), (std::vector<float>{1, 3, 5, 7}));
  EXPECT_EQ(c.weights.at("broadcast_row").to_float(), (std::vector<float>{0, 1, 2, 3, 4}));
  // Contiguous tensors are views into the file, others are gathered copies.
  EXPECT_EQ(c.weights.at("offset").owner, c.weights.at("broadcast_row").owner);
  EXPECT_NE(c.weights.at("transposed").owner, c.weights.at("offset").owner);
  fs::remove_all(tmp);
}

TEST(Checkpoint, EitherAliasNameAlone) {
  const std::string ctor = test::tiny_constructor(true, "dpt");
  WeightMap only_list;  // a checkpoint carrying only the ModuleList names scratch.layer_rn.{k-1}
  for (auto& [k, t] : test::tiny_weights(ctor)) {
    const std::string twin = dpt_alias_of(k);
    only_list.emplace(twin.empty() ? k : twin, t);
  }
  ASSERT_FALSE(only_list.count("downstream_head.dpt.scratch.layer1_rn.weight"));
  const Checkpoint c = assemble_checkpoint(parse_constructor(ctor), ctor, only_list, "x", "memory");
  EXPECT_EQ(c.weight("downstream_head.dpt.scratch.layer1_rn.weight").data,
            c.weight("downstream_head.dpt.scratch.layer_rn.0.weight").data);
  EXPECT_EQ(c.desc.dpt_layer_dims, (std::array<int, 4>{4, 8, 12, 16}));
  // Twins of different shapes are an error, not a silent pick.
  WeightMap both = only_list;
  both["downstream_head.dpt.scratch.layer1_rn.weight"] = HostTensor::from_floats({1}, {0});
  EXPECT_THROW(assemble_checkpoint(parse_constructor(ctor), ctor, both, "x", "memory"), Error);
}
