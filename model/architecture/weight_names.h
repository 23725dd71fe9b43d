#pragma once
// Checkpoint key names of the official networks, spelled once: the weight
// table (model/architecture/weight_schema.cpp) lists them and the forward code
// (vit_encoder, transformer, heads, networks) looks the weights up by them.
// Prefixes end in '.'; a tensor is prefix + "weight" or prefix + "bias".
#include <string>

namespace r3 {

namespace keys {

inline std::string indexed(const std::string& prefix, int i) { return prefix + std::to_string(i) + "."; }
inline std::string weight(const std::string& prefix) { return prefix + "weight"; }
inline std::string bias(const std::string& prefix) { return prefix + "bias"; }

// Decoders (under no prefix).
inline constexpr const char* kDecoderEmbed = "decoder_embed.";
inline constexpr const char* kDecoderBlocks = "dec_blocks.";
inline constexpr const char* kDecoderBlocks2 = "dec_blocks2.";         // DUSt3R's second view
inline constexpr const char* kDecoderNorm = "dec_norm.";
inline constexpr const char* kRefDecoderEmbed = "decoder_embed_ref.";  // Regist3R's reference side
inline constexpr const char* kRefDecoderBlocks = "dec_blocks_ref.";

// Inside a transformer block ("enc_blocks.3." + ...).
inline constexpr const char* kNorm1 = "norm1.";
inline constexpr const char* kQkv = "attn.qkv.";
inline constexpr const char* kAttnProj = "attn.proj.";
inline constexpr const char* kNorm2 = "norm2.";
inline constexpr const char* kNorm3 = "norm3.";  // decoder blocks: before the MLP
inline constexpr const char* kNormY = "norm_y.";  // decoder blocks: the cross-attention memory
inline constexpr const char* kCrossQ = "cross_attn.projq.";
inline constexpr const char* kCrossK = "cross_attn.projk.";
inline constexpr const char* kCrossV = "cross_attn.projv.";
inline constexpr const char* kCrossProj = "cross_attn.proj.";
inline constexpr const char* kFc1 = "mlp.fc1.";
inline constexpr const char* kFc2 = "mlp.fc2.";

// Heads: Regist3R has one, DUSt3R one per view.
inline constexpr const char* kHead = "downstream_head.";
inline constexpr const char* kHead1 = "downstream_head1.";
inline constexpr const char* kHead2 = "downstream_head2.";
inline constexpr const char* kLinearHeadProj = "proj.";  // under a head prefix

}  // namespace keys

// A ViT encoder: patch embedding, blocks, final norm.
struct EncoderNames {
  std::string patch_embed;  // "patch_embed.proj."
  std::string blocks;       // "enc_blocks."
  std::string norm;         // "enc_norm."
  std::string block(int i) const { return keys::indexed(blocks, i); }
  static EncoderNames target() { return {"patch_embed.proj.", "enc_blocks.", "enc_norm."}; }
  static EncoderNames reference() { return {"patch_embed_ref.proj.", "enc_blocks_ref.", "enc_norm_ref."}; }
};

// The DPT head under a head prefix ("downstream_head1.").
struct DptNames {
  std::string dpt;  // head prefix + "dpt."
  explicit DptNames(const std::string& head_prefix) : dpt(head_prefix + "dpt.") {}
  // act_postprocess.{hook}.{layer}: layer 0 the 1x1 projection, layer 1 the resampling.
  std::string act_postprocess(int hook, int layer) const {
    return keys::indexed(dpt + "act_postprocess." + std::to_string(hook) + ".", layer);
  }
  // scratch.layer{level}_rn (level 1..4), the name the aliased pair is listed under.
  std::string layer_rn(int level) const { return dpt + "scratch.layer" + std::to_string(level) + "_rn."; }
  // Fusion blocks: refinenet{4,3,2,1} consume layer {4,3,2,1}.
  std::string refinenet(int level) const { return dpt + "scratch.refinenet" + std::to_string(level) + "."; }
  std::string out_conv(int level) const { return refinenet(level) + "out_conv."; }
  // resConfUnit{unit}.conv{conv} of a fusion block (unit, conv: 1 or 2).
  std::string rcu(int level, int unit) const { return refinenet(level) + "resConfUnit" + std::to_string(unit) + "."; }
  std::string rcu_conv(int level, int unit, int conv) const { return rcu(level, unit) + "conv" + std::to_string(conv) + "."; }
  // Output convs head.0, head.2, head.4.
  std::string head(int i) const { return keys::indexed(dpt + "head.", i); }
};

}  // namespace r3
