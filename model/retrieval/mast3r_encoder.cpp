#include "model/retrieval/mast3r_encoder.h"

#include <algorithm>

#include "core/error.h"
#include "model/architecture/weight_schema.h"
#include "model/checkpoint/pth_file.h"

namespace r3 {

std::shared_ptr<EncoderCheckpoint> load_encoder_checkpoint(const std::string& path) {
  PthContents c = read_pth(path);
  auto out = std::make_shared<EncoderCheckpoint>();
  out->path = path;
  out->constructor = c.constructor;
  if (c.constructor.empty())
    throw Error(path + ": no args.model constructor string (not a MASt3R training checkpoint)");
  ModelConfig cfg;
  try {
    cfg = parse_constructor(c.constructor);
  } catch (const Error& e) {
    throw Error(path + ": args.model: " + e.what());
  }
  if (cfg.class_name != "AsymmetricMASt3R" && cfg.class_name != "AsymmetricCroCo3DStereo")
    throw Error(path + ": model class '" + cfg.class_name +
                "' is not a MASt3R backbone (expected AsymmetricMASt3R or AsymmetricCroCo3DStereo)");
  // Only the encoder runs: describe the rest as the plainest DUSt3R so the
  // head and output options of MASt3R (catmlp+dpt, pts3d+desc24) do not matter.
  cfg.class_name = "AsymmetricCroCo3DStereo";
  cfg.set("head_type", config_string("linear"));
  cfg.set("output_mode", config_string("pts3d"));
  cfg.kwargs.erase(std::remove_if(cfg.kwargs.begin(), cfg.kwargs.end(),
                                  [](auto& kv) { return kv.first == "depth_mode" || kv.first == "conf_mode"; }),
                   cfg.kwargs.end());
  try {
    out->desc = describe_config(cfg);
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  const auto rows = weight_schema_stage(out->desc, kStageTargetEncoder);
  bool any = false;
  for (const WeightSpec& s : rows) any |= c.weights.count(s.name) != 0;
  if (!any)
    throw Error(path + ": no encoder tensors (patch_embed.*, enc_blocks.*, enc_norm.*): the retrieval backbone needs "
                "the MASt3R encoder");
  for (const WeightSpec& s : rows) {
    auto it = c.weights.find(s.name);
    if (it == c.weights.end())
      throw Error(path + ": missing encoder tensor '" + s.name + "' (shape " + shape_string(s.shape) + ")");
    if (it->second.shape != s.shape)
      throw Error(path + ": encoder tensor '" + s.name + "' has shape " + it->second.shape_str() + " but " +
                  out->constructor.substr(0, out->constructor.find('(')) + " needs " + shape_string(s.shape));
    out->weights.emplace(s.name, it->second);
  }
  return out;
}

EncoderNetwork::EncoderNetwork(Context& ctx, std::shared_ptr<const EncoderCheckpoint> ckpt, WeightStorage storage)
    : NetworkBase(ctx, ckpt->desc,
                  [c = ckpt](const std::string& key) -> const HostTensor& {
                    auto it = c->weights.find(key);
                    if (it == c->weights.end()) throw Error(c->path + ": missing encoder tensor '" + key + "'");
                    return it->second;
                  },
                  storage, weight_schema_stage(ckpt->desc, kStageTargetEncoder)),
      ckpt_(std::move(ckpt)) {}

}  // namespace r3
