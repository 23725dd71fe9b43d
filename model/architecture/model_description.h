#pragma once
// What a network is: the one architecture description that the checkpoint
// loader derives (from the constructor arguments, checked against the
// tensors), the networks run and the tools print. Dims the constructor does
// not carry (the DPT head's feature_dim, last_dim and layer_dims) are read
// from tensor shapes. The tensors themselves are listed by weight_schema()
// (model/architecture/weight_schema.h).
#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "core/host_tensor.h"
#include "model/architecture/model_config.h"

namespace r3 {

using WeightMap = std::map<std::string, HostTensor>;

struct ModelDescription {
  enum class Kind { DUSt3R, Regist3R };
  enum class HeadType { Dpt, Linear };

  Kind kind = Kind::DUSt3R;
  int patch_size = 16;
  int enc_embed_dim = 0, enc_depth = 0, enc_num_heads = 0, enc_mlp_dim = 0;
  int dec_embed_dim = 0, dec_depth = 0, dec_num_heads = 0, dec_mlp_dim = 0;
  float rope_base = 100;                       // pos_embed 'RoPE100'
  std::array<int, 2> img_size{224, 224};       // training size (informative)
  HeadType head_type = HeadType::Linear;
  std::string depth_mode = "exp";
  double depth_min = 0, depth_max = 0;         // -inf, inf for the public models
  bool has_conf = true;
  std::string conf_mode = "exp";               // empty when conf_mode=None
  double conf_min = 1, conf_max = 0;
  int head_out_channels = 4;                   // 3 + has_conf
  // DPT head (head_type == Dpt), read from tensor shapes.
  int dpt_feature_dim = 0;                     // scratch.layer*_rn output channels
  int dpt_head_mid_dim = 0;                    // head.0 output channels (feature_dim / 2 upstream)
  int dpt_last_dim = 0;                        // head.2 output channels
  std::array<int, 4> dpt_layer_dims{};         // act_postprocess.{k}.0 output channels
  int ref_in_channels = 0;                     // Regist3R reference patch embedding input: 7
  int64_t param_count = 0;                     // tensors the architecture uses (shared ones once)
  std::vector<std::pair<std::string, int64_t>> part_params;  // "encoder", "decoder", "head1", ...

  // DPT hooks into the decoder token list [enc, blk1, ..., blk_D]: [0, D/2, 3D/4, D], D = dec_depth.
  std::array<int, 4> dpt_hooks() const { return {0, dec_depth * 2 / 4, dec_depth * 3 / 4, dec_depth}; }
  int enc_head_dim() const { return enc_embed_dim / enc_num_heads; }
  int dec_head_dim() const { return dec_embed_dim / dec_num_heads; }
  const char* kind_name() const { return kind == Kind::Regist3R ? "Regist3R" : "DUSt3R"; }
  const char* head_type_name() const { return head_type == HeadType::Dpt ? "dpt" : "linear"; }
  // "downstream_head1.", "downstream_head2." (DUSt3R) or "downstream_head." (Regist3R).
  std::vector<std::string> head_prefixes() const;

  // The official full-size architecture (ViT-L/16 encoder 24x1024, ViT-B
  // decoder 12x768, DPT head 256/128/[96, 192, 384, 768]), from its constructor.
  static ModelDescription official(Kind kind);

  std::string to_json() const;                 // what `convert` stores in __metadata__
  static ModelDescription from_json(const std::string& text);  // throws r3::Error
  bool operator==(const ModelDescription&) const = default;
};

// The official constructor string of `kind` with `head` and the given depths
// (the full-size model at 24 / 12; smaller depths for quick tests).
std::string official_constructor(ModelDescription::Kind kind, ModelDescription::HeadType head, int enc_depth = 24,
                                 int dec_depth = 12);

// Builds the description from the constructor (class name and kwargs, with the
// official defaults for absent ones) and the tensor shapes, then validates:
// throws r3::Error naming the first missing or mismatched tensor with both shapes.
// AsymmetricMASt3R and unknown classes are refused with a clear message.
ModelDescription describe_model(const ModelConfig& config, const WeightMap& weights);

// The description from the constructor alone, with the official DPT dims
// (256, 128, [96, 192, 384, 768]) and 7 reference channels; no parameter counts.
// For building checkpoints (the random-weight generator), not for loading them.
ModelDescription describe_config(const ModelConfig& config);

}  // namespace r3
