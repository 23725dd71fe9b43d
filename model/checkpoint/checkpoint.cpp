#include "model/checkpoint/checkpoint.h"

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/error.h"
#include "model/checkpoint/pth_file.h"
#include "model/checkpoint/safetensors.h"

namespace fs = std::filesystem;

namespace r3 {
namespace {

// The DPT scratch module holds layer{k}_rn and a ModuleList layer_rn[k-1] of the same convs.
bool layer_rn_twin(const std::string& key, std::string* twin) {
  static const std::string scratch = ".dpt.scratch.";
  const size_t at = key.find(scratch);
  if (at == std::string::npos) return false;
  const size_t p = at + scratch.size();
  const std::string head = key.substr(0, p);
  // layer{k}_rn.<rest>, k = 1..4
  if (key.compare(p, 5, "layer") == 0 && p + 9 <= key.size() && key[p + 5] >= '1' && key[p + 5] <= '4' &&
      key.compare(p + 6, 3, "_rn") == 0 && (p + 9 == key.size() || key[p + 9] == '.')) {
    *twin = head + "layer_rn." + char(key[p + 5] - 1) + key.substr(p + 9);
    return true;
  }
  // layer_rn.{k}.<rest>, k = 0..3
  if (key.compare(p, 9, "layer_rn.") == 0 && p + 10 <= key.size() && key[p + 9] >= '0' && key[p + 9] <= '3' &&
      (p + 10 == key.size() || key[p + 10] == '.')) {
    *twin = head + "layer" + char(key[p + 9] + 1) + "_rn" + key.substr(p + 10);
    return true;
  }
  return false;
}

bool same_view(const HostTensor& a, const HostTensor& b) {
  return a.data == b.data && a.nbytes == b.nbytes && a.dtype == b.dtype && a.shape == b.shape;
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw Error(p.string() + ": cannot read");
  std::ostringstream s;
  s << in.rdbuf();
  if (s.str().size() > (16u << 20)) throw Error(p.string() + ": larger than 16 MiB, not a config file");
  return s.str();
}

// A Hugging Face config.json carries kwargs but no class name: tell the classes apart by content.
ModelConfig hf_config(const fs::path& config_path, const WeightMap& w) {
  ModelConfig c = parse_hf_config(read_text(config_path), config_path.string());
  const std::string head = c.get_string("head_type", ""), out = c.get_string("output_mode", "");
  if (w.count("patch_embed_ref.proj.weight")) c.class_name = "Regist3R";
  else if (head.find("catmlp") != std::string::npos || out.find("desc") != std::string::npos) c.class_name = "AsymmetricMASt3R";
  else c.class_name = "AsymmetricCroCo3DStereo";
  return c;
}

Checkpoint from_safetensors(const SafetensorsFile& f, const fs::path& config_path, const std::string& source,
                            const std::string& format) {
  WeightMap w(f.tensors.begin(), f.tensors.end());
  auto mc = f.metadata.find(kMetaConstructor);
  if (mc != f.metadata.end() && config_path.empty()) {
    Checkpoint c = assemble_checkpoint(parse_constructor(mc->second), mc->second, std::move(w), source, format);
    auto md = f.metadata.find(kMetaDescription);
    if (md != f.metadata.end() && !(ModelDescription::from_json(md->second) == c.desc))
      throw Error(source + ": the model description in __metadata__ disagrees with the tensors (" + md->second.substr(0, 200) +
                  " vs " + c.desc.to_json().substr(0, 200) + ")");
    return c;
  }
  if (config_path.empty())
    throw Error(source + ": no model description (neither regist3r metadata nor a config.json beside it)");
  ModelConfig cfg = hf_config(config_path, w);
  std::string ctor = cfg.to_python();
  return assemble_checkpoint(std::move(cfg), std::move(ctor), std::move(w), source, format);
}

}  // namespace

std::string dpt_alias_of(const std::string& key) {
  std::string twin;
  return layer_rn_twin(key, &twin) ? twin : std::string();
}

const HostTensor& Checkpoint::weight(const std::string& key) const {
  auto it = weights.find(key);
  if (it != weights.end()) return it->second;
  std::string twin;
  if (layer_rn_twin(key, &twin) && (it = weights.find(twin)) != weights.end()) return it->second;
  throw Error(source_path + ": no tensor named '" + key + "'");
}

Checkpoint assemble_checkpoint(ModelConfig config, std::string constructor, WeightMap weights, std::string source_path,
                               std::string format) {
  // Either name of an aliased DPT pair may be missing (safetensors exports keep one).
  std::vector<std::pair<std::string, HostTensor>> add;
  for (auto& [k, t] : weights) {
    std::string twin;
    if (!layer_rn_twin(k, &twin)) continue;
    auto it = weights.find(twin);
    if (it == weights.end()) add.emplace_back(twin, t);
    else if (it->second.shape != t.shape || it->second.dtype != t.dtype)
      throw Error(source_path + ": aliased tensors '" + k + "' " + t.shape_str() + " and '" + twin + "' " +
                  it->second.shape_str() + " differ");
  }
  for (auto& [k, t] : add) weights.emplace(k, t);

  if (config.class_name == "AsymmetricCroCo3DStereo") {
    // The official load_state_dict copies dec_blocks into dec_blocks2 when the latter is absent.
    bool has2 = false;
    for (auto& [k, t] : weights) has2 |= k.rfind("dec_blocks2.", 0) == 0;
    if (!has2) {
      add.clear();
      for (auto& [k, t] : weights)
        if (k.rfind("dec_blocks.", 0) == 0) add.emplace_back("dec_blocks2." + k.substr(11), t);
      for (auto& [k, t] : add) weights.emplace(k, t);
    }
  }
  if (config.class_name == "Regist3R") {
    // The official load_state_dict keeps the first 4 output channels of head.4 (a larger head is cut).
    bool conf = true;
    if (const ConfigValue* v = config.find("conf_mode")) conf = v->type != ConfigValue::Type::None;
    const int64_t channels = conf ? 4 : 3;
    for (const char* name : {"downstream_head.dpt.head.4.weight", "downstream_head.dpt.head.4.bias"}) {
      auto it = weights.find(name);
      if (it == weights.end() || it->second.shape.empty() || it->second.shape[0] <= channels) continue;
      HostTensor& t = it->second;
      const size_t row = t.nbytes / size_t(t.shape[0]);
      t.shape[0] = channels;
      t.nbytes = row * size_t(channels);
    }
  }

  Checkpoint c;
  c.desc = describe_model(config, weights);
  c.config = std::move(config);
  c.constructor = std::move(constructor);
  c.weights = std::move(weights);
  c.source_path = std::move(source_path);
  c.format = std::move(format);
  return c;
}

Checkpoint load_checkpoint(const std::string& path) {
  std::error_code ec;
  const fs::path p(path);
  try {
    if (fs::is_directory(p, ec)) {
      const fs::path cfg = p / "config.json", st = p / "model.safetensors";
      if (!fs::exists(cfg) || !fs::exists(st))
        throw Error(path + ": a model folder needs config.json and model.safetensors");
      return from_safetensors(SafetensorsFile::open(st.string()), cfg, path, "hf");
    }
    if (!fs::exists(p, ec)) throw Error(path + ": no such file");
    char magic[4] = {};
    {
      std::ifstream in(p, std::ios::binary);
      if (!in) throw Error(path + ": cannot open");
      in.read(magic, 4);
    }
    if (magic[0] == 'P' && magic[1] == 'K') {
      PthContents pth = read_pth(path);
      if (pth.constructor.empty())
        throw Error(path + ": checkpoint has no args.model constructor string (entries: " +
                    [&] { std::string s; for (auto& k : pth.top_level_keys) s += (s.empty() ? "" : ", ") + k; return s; }() + ")");
      ModelConfig cfg = parse_constructor(pth.constructor);
      std::string ctor = pth.constructor;
      return assemble_checkpoint(std::move(cfg), std::move(ctor), std::move(pth.weights), path, "pth");
    }
    SafetensorsFile f;
    try {
      f = SafetensorsFile::open(path);
    } catch (const Error& e) {
      throw Error(path + ": neither a torch.save zip nor a valid safetensors file (" + e.what() + ")");
    }
    fs::path cfg;
    if (!f.metadata.count(kMetaConstructor)) {
      fs::path beside = p.parent_path() / "config.json";
      if (fs::exists(beside, ec)) cfg = beside;
    }
    return from_safetensors(f, cfg, path, "safetensors");
  } catch (const Error& e) {
    const std::string msg = e.what();
    if (msg.rfind(path, 0) == 0) throw;
    throw Error(path + ": " + msg);
  }
}

void save_checkpoint_safetensors(const Checkpoint& ckpt, const std::string& path, bool fp16) {
  std::vector<std::pair<std::string, HostTensor>> out;
  for (auto& [k, t] : ckpt.weights) {
    // Aliases are recreated on load: write each shared tensor once.
    std::string twin;
    if (layer_rn_twin(k, &twin) && k.find(".layer_rn.") != std::string::npos) {
      auto it = ckpt.weights.find(twin);
      if (it != ckpt.weights.end() && same_view(it->second, t)) continue;
    }
    if (k.rfind("dec_blocks2.", 0) == 0) {
      auto it = ckpt.weights.find("dec_blocks." + k.substr(12));
      if (it != ckpt.weights.end() && same_view(it->second, t)) continue;
    }
    const bool is_float = t.dtype == DType::F32 || t.dtype == DType::F64 || t.dtype == DType::BF16;
    if (fp16 && is_float) {
      const size_t n = size_t(t.numel());
      std::vector<std::byte> h(n * 2);
      for (size_t i = 0; i < n; ++i) {
        float f;
        if (t.dtype == DType::F32) {
          std::memcpy(&f, t.data + 4 * i, 4);
        } else if (t.dtype == DType::BF16) {
          uint16_t b;
          std::memcpy(&b, t.data + 2 * i, 2);
          f = bfloat16_to_float(b);
        } else {
          double d;
          std::memcpy(&d, t.data + 8 * i, 8);
          f = float(d);
        }
        const uint16_t v = float_to_half(f);
        std::memcpy(h.data() + 2 * i, &v, 2);
      }
      out.emplace_back(k, HostTensor::from_bytes(DType::F16, t.shape, std::move(h)));
    } else {
      out.emplace_back(k, t);
    }
  }
  // Re-derive the description from what is written (dtypes do not enter it, so it equals ckpt.desc).
  write_safetensors(path, out,
                    {{"format", "pt"}, {kMetaConstructor, ckpt.constructor}, {kMetaDescription, ckpt.desc.to_json()}});
}

}  // namespace r3
