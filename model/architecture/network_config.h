#pragma once
// What the network code needs to know about an architecture: widths, depths,
// head counts, RoPE base and head dims. Derived from a checkpoint's model
// description (model/checkpoint/checkpoint.h), never from constants.
#include <array>
#include <string>

namespace r3 {

enum class NetworkKind { DUSt3R, Regist3R };
enum class HeadKind { Dpt, Linear };

struct NetworkConfig {
  NetworkKind kind = NetworkKind::DUSt3R;
  int patch_size = 16;
  int enc_dim = 1024, enc_depth = 24, enc_heads = 16, enc_mlp_dim = 4096;
  int dec_dim = 768, dec_depth = 12, dec_heads = 12, dec_mlp_dim = 3072;
  float rope_base = 100.f;
  int ref_in_channels = 7;  // Regist3R reference encoder input: RGB, normalised XYZ, confidence
  HeadKind head = HeadKind::Dpt;
  int dpt_feature_dim = 256, dpt_head_mid_dim = 128, dpt_last_dim = 128;
  std::array<int, 4> dpt_layer_dims{96, 192, 384, 768};
  // DPT hooks into the decoder token list [enc, blk1, ..., blk_D]: [0, D/2, 3D/4, D].
  std::array<int, 4> dpt_hooks() const { return {0, dec_depth * 2 / 4, dec_depth * 3 / 4, dec_depth}; }
  int enc_head_dim() const { return enc_dim / enc_heads; }
  int dec_head_dim() const { return dec_dim / dec_heads; }

  // The official full-size architecture (ViT-L/16 encoder, ViT-B decoder, DPT head).
  static NetworkConfig official(NetworkKind kind);
};

}  // namespace r3
