#pragma once
// Small synthetic checkpoints and file helpers for the checkpoint tests: they
// need no golden data, so the hostile-input and fuzz tests always run.
#include <unistd.h>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include "model/architecture/model_config.h"
#include "model/architecture/model_description.h"
#include "model/architecture/weight_schema.h"
#include "model/checkpoint/checkpoint.h"
#include "model/checkpoint/pth_writer.h"

namespace r3::test {

inline std::string scratch_dir(const std::string& name) {
  auto d = std::filesystem::temp_directory_path() / ("r3_ckpt_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::create_directories(d);
  return d.string();
}

inline std::vector<std::byte> read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::vector<char> c((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::vector<std::byte> b(c.size());
  if (!c.empty()) std::memcpy(b.data(), c.data(), c.size());
  return b;
}

inline void write_bytes(const std::string& path, const std::vector<std::byte>& b) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
}

// A tiny DUSt3R (linear heads, 1+1 blocks, width 32) or Regist3R constructor.
inline std::string tiny_constructor(bool regist3r, const std::string& head = "linear") {
  return std::string(regist3r ? "Regist3R" : "AsymmetricCroCo3DStereo") +
         "(enc_depth=1, dec_depth=" + (head == "dpt" ? "10" : "1") +
         ", enc_embed_dim=32, dec_embed_dim=32, enc_num_heads=2, dec_num_heads=2, pos_embed='RoPE100', "
         "patch_embed_cls='ManyAR_PatchEmbed', img_size=(512, 512), head_type='" + head +
         "', output_mode='pts3d', depth_mode=('exp', -inf, inf), conf_mode=('exp', 1, inf))";
}

// Every tensor of the architecture with distinct deterministic values, plus mask_token.
inline std::vector<std::pair<std::string, HostTensor>> tiny_weights(const std::string& constructor) {
  ModelDescription d = describe_config(parse_constructor(constructor));
  d.dpt_feature_dim = 8;  // keep a DPT head small
  d.dpt_head_mid_dim = 4;
  d.dpt_last_dim = 4;
  d.dpt_layer_dims = {4, 8, 12, 16};
  std::vector<WeightSpec> specs = weight_schema(d);
  specs.push_back({"mask_token", {1, 1, d.dec_embed_dim}, "", WeightLayout::Plain, "extra"});
  std::vector<std::pair<std::string, HostTensor>> w;
  uint32_t counter = 1;
  for (auto& s : specs) {
    int64_t n = 1;
    for (auto v : s.shape) n *= v;
    std::vector<float> v(static_cast<size_t>(n));
    for (auto& x : v) x = float(counter++ % 1000) * 0.001f - 0.5f;
    w.emplace_back(s.name, HostTensor::from_floats(s.shape, std::move(v)));
  }
  return w;
}

// Emits `name: _rebuild_tensor_v2(storage key, offset, shape, stride, False, OrderedDict())`
// as a dict item (the caller opened the MARK and closes it with SETITEMS).
inline void emit_tensor_item(PickleEmitter& p, const std::string& name, const std::string& key, int64_t storage_numel,
                             int64_t offset, const std::vector<int64_t>& shape, std::vector<int64_t> stride = {},
                             const std::string& storage_class = "FloatStorage") {
  if (stride.empty()) {
    stride.resize(shape.size());
    int64_t st = 1;
    for (size_t k = shape.size(); k-- > 0;) { stride[k] = st; st *= shape[k]; }
  }
  p.str(name).global("torch._utils", "_rebuild_tensor_v2").mark();
  p.mark().str("storage").global("torch", storage_class).str(key).str("cpu").integer(storage_numel).tuple().binpersid();
  p.integer(offset).mark();
  for (auto d : shape) p.integer(d);
  p.tuple().mark();
  for (auto s : stride) p.integer(s);
  p.tuple().boolean(false).global("collections", "OrderedDict").empty_tuple().reduce().tuple().reduce();
}

inline std::string write_tiny_pth(const std::string& dir, bool regist3r, const std::string& head = "linear") {
  const std::string path = dir + "/" + (regist3r ? "regist3r" : "dust3r") + "_" + head + ".pth";
  const std::string ctor = tiny_constructor(regist3r, head);
  write_pth(path, ctor, tiny_weights(ctor), 3);
  return path;
}

}  // namespace r3::test
