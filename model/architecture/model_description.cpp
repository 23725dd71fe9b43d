#include "model/architecture/model_description.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "model/architecture/weight_names.h"
#include "model/architecture/weight_schema.h"

namespace r3 {
namespace {

using Shape = std::vector<int64_t>;

std::string shape_str(const Shape& s) {
  std::string out = "[";
  for (size_t k = 0; k < s.size(); ++k) out += (k ? ", " : "") + std::to_string(s[k]);
  return out + "]";
}

// Shape of a tensor the description is derived from; missing or of the wrong rank is an error.
const Shape& derive_from(const WeightMap& w, const std::string& key, size_t rank) {
  auto it = w.find(key);
  if (it == w.end()) throw Error("checkpoint: missing tensor '" + key + "'");
  if (it->second.shape.size() != rank)
    throw Error("checkpoint: tensor '" + key + "' has shape " + it->second.shape_str() + ", expected " +
                std::to_string(rank) + " dimensions");
  return it->second.shape;
}

std::pair<std::string, std::pair<double, double>> read_mode(const ModelConfig& c, const std::string& name,
                                                            const char* def_mode, double def_min, double def_max,
                                                            bool* present) {
  const ConfigValue* v = c.find(name);
  *present = true;
  if (!v) return {def_mode, {def_min, def_max}};
  if (v->type == ConfigValue::Type::None) {
    *present = false;
    return {"", {0, 0}};
  }
  if (!v->is_sequence() || v->items.size() != 3 || v->items[0].type != ConfigValue::Type::String ||
      !v->items[1].is_number() || !v->items[2].is_number())
    throw Error("model config: " + name + "=" + v->repr() + " is not (mode, min, max)");
  return {v->items[0].s, {v->items[1].number(), v->items[2].number()}};
}

int checked_dim(int64_t v, const char* name) {
  if (v <= 0 || v > (1 << 20)) throw Error("model config: " + std::string(name) + "=" + std::to_string(v) + " is out of range");
  return int(v);
}

nlohmann::ordered_json number_json(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  return v;
}
double json_number(const nlohmann::ordered_json& j) {
  if (j.is_string()) {
    const std::string& s = j.get_ref<const std::string&>();
    if (s == "inf") return INFINITY;
    if (s == "-inf") return -INFINITY;
    if (s == "nan") return NAN;
    throw Error("model description: '" + s + "' is not a number");
  }
  return j.get<double>();
}

}  // namespace

std::vector<std::string> ModelDescription::head_prefixes() const {
  if (kind == Kind::Regist3R) return {keys::kHead};
  return {keys::kHead1, keys::kHead2};
}

std::string official_constructor(ModelDescription::Kind kind, ModelDescription::HeadType head, int enc_depth,
                                 int dec_depth) {
  return std::string(kind == ModelDescription::Kind::DUSt3R ? "AsymmetricCroCo3DStereo" : "Regist3R") +
         "(pos_embed='RoPE100', patch_embed_cls='ManyAR_PatchEmbed', img_size=(512, 512), head_type='" +
         (head == ModelDescription::HeadType::Dpt ? "dpt" : "linear") +
         "', output_mode='pts3d', depth_mode=('exp', -inf, inf), conf_mode=('exp', 1, inf), enc_embed_dim=1024, "
         "enc_depth=" + std::to_string(enc_depth) + ", enc_num_heads=16, dec_embed_dim=768, dec_depth=" +
         std::to_string(dec_depth) + ", dec_num_heads=12)";
}

ModelDescription ModelDescription::official(Kind kind) {
  return describe_config(parse_constructor(official_constructor(kind, HeadType::Dpt)));
}

ModelDescription describe_config(const ModelConfig& c) {
  ModelDescription d;
  if (c.class_name == "AsymmetricCroCo3DStereo") {
    d.kind = ModelDescription::Kind::DUSt3R;
  } else if (c.class_name == "Regist3R") {
    d.kind = ModelDescription::Kind::Regist3R;
  } else if (c.class_name == "AsymmetricMASt3R") {
    throw Error("AsymmetricMASt3R (MASt3R) checkpoints are not supported yet; use a DUSt3R "
                "(AsymmetricCroCo3DStereo) or Regist3R checkpoint");
  } else {
    throw Error("unsupported model class '" + c.class_name +
                "' (expected AsymmetricCroCo3DStereo or Regist3R)");
  }
  // CroCoNet defaults (croco/models/croco.py) for arguments the string leaves out.
  d.enc_embed_dim = checked_dim(c.get_int("enc_embed_dim", 768), "enc_embed_dim");
  d.enc_depth = checked_dim(c.get_int("enc_depth", 12), "enc_depth");
  d.enc_num_heads = checked_dim(c.get_int("enc_num_heads", 12), "enc_num_heads");
  d.dec_embed_dim = checked_dim(c.get_int("dec_embed_dim", 512), "dec_embed_dim");
  d.dec_depth = checked_dim(c.get_int("dec_depth", 8), "dec_depth");
  d.dec_num_heads = checked_dim(c.get_int("dec_num_heads", 16), "dec_num_heads");
  d.patch_size = checked_dim(c.get_int("patch_size", 16), "patch_size");
  const double mlp_ratio = c.get_number("mlp_ratio", 4.0);
  if (!(mlp_ratio > 0 && mlp_ratio < 64)) throw Error("model config: mlp_ratio out of range");
  d.enc_mlp_dim = int(d.enc_embed_dim * mlp_ratio);
  d.dec_mlp_dim = int(d.dec_embed_dim * mlp_ratio);
  for (auto [dim, heads, what] : {std::tuple{d.enc_embed_dim, d.enc_num_heads, "encoder"},
                                  std::tuple{d.dec_embed_dim, d.dec_num_heads, "decoder"}}) {
    if (dim % heads || (dim / heads) % 4)
      throw Error(std::string("model config: ") + what + " width " + std::to_string(dim) + " with " +
                  std::to_string(heads) + " heads does not give a head dim divisible by 4 (2D RoPE)");
  }
  if (!c.get_bool("norm_im2_in_dec", true)) throw Error("model config: norm_im2_in_dec=False is not supported");

  const std::string pos = c.get_string("pos_embed", "cosine");
  if (pos.rfind("RoPE", 0) != 0 || pos.size() == 4)
    throw Error("model config: pos_embed='" + pos + "' is not supported (only RoPE<base>, e.g. 'RoPE100')");
  char* end = nullptr;
  d.rope_base = std::strtof(pos.c_str() + 4, &end);
  if (*end || !(d.rope_base > 0)) throw Error("model config: pos_embed='" + pos + "' has no valid RoPE base");

  if (const ConfigValue* s = c.find("img_size")) {
    if (s->type == ConfigValue::Type::Int) d.img_size = {int(s->i), int(s->i)};
    else if (s->is_sequence() && s->items.size() == 2 && s->items[0].type == ConfigValue::Type::Int &&
             s->items[1].type == ConfigValue::Type::Int)
      d.img_size = {int(s->items[0].i), int(s->items[1].i)};
    else throw Error("model config: img_size=" + s->repr() + " is not an int or a pair");
  }
  const std::string pe = c.get_string("patch_embed_cls", "PatchEmbedDust3R");
  if (pe != "PatchEmbedDust3R" && pe != "ManyAR_PatchEmbed")  // ManyAR is treated as PatchEmbedDust3R
    throw Error("model config: patch_embed_cls='" + pe + "' is not supported");
  const std::string output_mode = c.get_string("output_mode", "pts3d");
  if (output_mode != "pts3d") throw Error("model config: output_mode='" + output_mode + "' is not supported");

  bool has_depth = true;
  auto depth = read_mode(c, "depth_mode", "exp", -INFINITY, INFINITY, &has_depth);
  if (!has_depth) throw Error("model config: depth_mode=None is not supported");
  d.depth_mode = depth.first;
  d.depth_min = depth.second.first;
  d.depth_max = depth.second.second;
  auto conf = read_mode(c, "conf_mode", "exp", 1, INFINITY, &d.has_conf);
  d.conf_mode = conf.first;
  d.conf_min = conf.second.first;
  d.conf_max = conf.second.second;
  d.head_out_channels = 3 + (d.has_conf ? 1 : 0);

  const std::string head = c.get_string("head_type", "linear");
  if (head == "dpt") d.head_type = ModelDescription::HeadType::Dpt;
  else if (head == "linear") d.head_type = ModelDescription::HeadType::Linear;
  else throw Error("model config: head_type='" + head + "' is not supported (dpt or linear)");

  if (d.kind == ModelDescription::Kind::Regist3R) d.ref_in_channels = 7;
  if (d.head_type == ModelDescription::HeadType::Dpt) {
    if (d.dec_depth <= 9) throw Error("model config: a DPT head needs dec_depth > 9, got " + std::to_string(d.dec_depth));
    if (d.patch_size != 16) throw Error("model config: a DPT head needs patch_size 16");
    // The official DPT dims (dust3r/heads/dpt_head.py); describe_model replaces them with the tensors' dims.
    d.dpt_feature_dim = 256;
    d.dpt_head_mid_dim = 128;
    d.dpt_last_dim = 128;
    d.dpt_layer_dims = {96, 192, 384, 768};
  }
  return d;
}

ModelDescription describe_model(const ModelConfig& c, const WeightMap& w) {
  ModelDescription d = describe_config(c);
  if (d.kind == ModelDescription::Kind::Regist3R)
    d.ref_in_channels = checked_dim(derive_from(w, "patch_embed_ref.proj.weight", 4)[1], "reference input channels");
  if (d.head_type == ModelDescription::HeadType::Dpt) {
    // Read the inner dims from the first head; the validation below checks every head against them.
    const std::string q = d.head_prefixes()[0] + "dpt.";
    d.dpt_feature_dim = checked_dim(derive_from(w, q + "scratch.refinenet1.out_conv.weight", 4)[0], "DPT feature_dim");
    for (int k = 0; k < 4; ++k)
      d.dpt_layer_dims[size_t(k)] = checked_dim(
          derive_from(w, q + "act_postprocess." + std::to_string(k) + ".0.weight", 4)[0], "DPT layer dim");
    d.dpt_head_mid_dim = checked_dim(derive_from(w, q + "head.0.weight", 4)[0], "DPT head.0 channels");
    d.dpt_last_dim = checked_dim(derive_from(w, q + "head.2.weight", 4)[0], "DPT last_dim");
  }

  // Validate every tensor and count parameters per part.
  for (const WeightSpec& s : weight_schema(d)) {
    auto it = w.find(s.name);
    if (it == w.end())
      throw Error("checkpoint: missing tensor '" + s.name + "' (the architecture needs shape " + shape_str(s.shape) + ")");
    if (it->second.shape != s.shape)
      throw Error("checkpoint: tensor '" + s.name + "' has shape " + it->second.shape_str() +
                  " but the architecture needs " + shape_str(s.shape));
    const int64_t n = it->second.numel();
    d.param_count += n;
    if (d.part_params.empty() || d.part_params.back().first != s.part) d.part_params.emplace_back(s.part, 0);
    d.part_params.back().second += n;
  }
  return d;
}

std::string ModelDescription::to_json() const {
  nlohmann::ordered_json j;
  j["kind"] = kind_name();
  j["patch_size"] = patch_size;
  j["enc_embed_dim"] = enc_embed_dim;
  j["enc_depth"] = enc_depth;
  j["enc_num_heads"] = enc_num_heads;
  j["enc_mlp_dim"] = enc_mlp_dim;
  j["dec_embed_dim"] = dec_embed_dim;
  j["dec_depth"] = dec_depth;
  j["dec_num_heads"] = dec_num_heads;
  j["dec_mlp_dim"] = dec_mlp_dim;
  j["rope_base"] = rope_base;
  j["img_size"] = img_size;
  j["head_type"] = head_type_name();
  j["depth_mode"] = {depth_mode, number_json(depth_min), number_json(depth_max)};
  if (has_conf) j["conf_mode"] = {conf_mode, number_json(conf_min), number_json(conf_max)};
  else j["conf_mode"] = nullptr;
  j["head_out_channels"] = head_out_channels;
  if (head_type == HeadType::Dpt) {
    j["dpt_feature_dim"] = dpt_feature_dim;
    j["dpt_head_mid_dim"] = dpt_head_mid_dim;
    j["dpt_last_dim"] = dpt_last_dim;
    j["dpt_layer_dims"] = dpt_layer_dims;
    j["dpt_hooks"] = dpt_hooks();  // derived from dec_depth; kept for readers of the metadata
  }
  j["ref_in_channels"] = ref_in_channels;
  j["param_count"] = param_count;
  nlohmann::ordered_json parts = nlohmann::ordered_json::array();
  for (auto& [name, n] : part_params) parts.push_back({name, n});
  j["part_params"] = parts;
  return j.dump();
}

ModelDescription ModelDescription::from_json(const std::string& text) {
  ModelDescription d;
  try {
    auto j = nlohmann::ordered_json::parse(text);
    const std::string kind = j.at("kind").get<std::string>();
    if (kind == "Regist3R") d.kind = Kind::Regist3R;
    else if (kind == "DUSt3R") d.kind = Kind::DUSt3R;
    else throw Error("unknown kind '" + kind + "'");
    d.patch_size = j.at("patch_size").get<int>();
    d.enc_embed_dim = j.at("enc_embed_dim").get<int>();
    d.enc_depth = j.at("enc_depth").get<int>();
    d.enc_num_heads = j.at("enc_num_heads").get<int>();
    d.enc_mlp_dim = j.at("enc_mlp_dim").get<int>();
    d.dec_embed_dim = j.at("dec_embed_dim").get<int>();
    d.dec_depth = j.at("dec_depth").get<int>();
    d.dec_num_heads = j.at("dec_num_heads").get<int>();
    d.dec_mlp_dim = j.at("dec_mlp_dim").get<int>();
    d.rope_base = j.at("rope_base").get<float>();
    d.img_size = j.at("img_size").get<std::array<int, 2>>();
    const std::string head = j.at("head_type").get<std::string>();
    if (head != "dpt" && head != "linear") throw Error("unknown head_type '" + head + "'");
    d.head_type = head == "dpt" ? HeadType::Dpt : HeadType::Linear;
    const auto& dm = j.at("depth_mode");
    d.depth_mode = dm.at(0).get<std::string>();
    d.depth_min = json_number(dm.at(1));
    d.depth_max = json_number(dm.at(2));
    const auto& cm = j.at("conf_mode");
    d.has_conf = !cm.is_null();
    if (d.has_conf) {
      d.conf_mode = cm.at(0).get<std::string>();
      d.conf_min = json_number(cm.at(1));
      d.conf_max = json_number(cm.at(2));
    } else {
      d.conf_mode.clear();
      d.conf_min = d.conf_max = 0;
    }
    d.head_out_channels = j.at("head_out_channels").get<int>();
    if (d.head_type == HeadType::Dpt) {
      d.dpt_feature_dim = j.at("dpt_feature_dim").get<int>();
      d.dpt_head_mid_dim = j.at("dpt_head_mid_dim").get<int>();
      d.dpt_last_dim = j.at("dpt_last_dim").get<int>();
      d.dpt_layer_dims = j.at("dpt_layer_dims").get<std::array<int, 4>>();
      if (j.at("dpt_hooks").get<std::array<int, 4>>() != d.dpt_hooks())
        throw Error("dpt_hooks do not match dec_depth " + std::to_string(d.dec_depth));
    }
    d.ref_in_channels = j.at("ref_in_channels").get<int>();
    d.param_count = j.at("param_count").get<int64_t>();
    for (const auto& p : j.at("part_params")) d.part_params.emplace_back(p.at(0).get<std::string>(), p.at(1).get<int64_t>());
  } catch (const Error& e) {
    throw Error(std::string("model description: ") + e.what());
  } catch (const std::exception& e) {
    throw Error(std::string("model description is malformed: ") + e.what());
  }
  return d;
}

}  // namespace r3
