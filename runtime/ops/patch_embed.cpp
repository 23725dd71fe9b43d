#include "runtime/ops/patch_embed.h"

#include "runtime/ops/op_util.h"
#include "runtime/ops/param_format.h"
#include "runtime/ops/patch_embed_shader.h"

namespace r3::ops {

void record_patch_embed(CommandStream& cs, const DeviceTensor& img, const DeviceTensor& w,
                        const DeviceTensor& bias, const DeviceTensor& tokens, int patch) {
  Context& ctx = cs.context();
  const std::string op = "patch_embed";
  require(patch >= 1 && patch <= 64, op, "patch size " + std::to_string(patch) + " out of range 1..64");
  require(img.shape.size() == 4, op, "image must be [B, Cin, H, W], got " + img.shape_str());
  const int64_t B = img.shape[0], Cin = img.shape[1], H = img.shape[2], W = img.shape[3];
  require(B >= 1 && Cin >= 1 && H >= patch && W >= patch && H % patch == 0 && W % patch == 0, op,
          "image " + img.shape_str() + " must have H and W multiples of the patch size " + std::to_string(patch));
  require(w.shape.size() == 4 && w.shape[1] == Cin && w.shape[2] == patch && w.shape[3] == patch && w.shape[0] >= 1, op,
          "weight " + w.shape_str() + " is not [C, " + std::to_string(Cin) + ", " + std::to_string(patch) + ", " +
              std::to_string(patch) + "]");
  const int64_t C = w.shape[0], h = H / patch, wt = W / patch, N = h * wt;
  require(bias.numel() == C, op, "bias must have " + std::to_string(C) + " values, got " + bias.shape_str());
  const std::vector<int64_t> tshape{B, N, C};
  require(tokens.shape == tshape, op, "tokens " + tokens.shape_str() + " are not [" + std::to_string(B) + ", " +
                                          std::to_string(N) + ", " + std::to_string(C) + "]");
  require_float32(op, {&img, &tokens}, "float32 image and tokens");

  require(is_param_dtype(w) && is_param_dtype(bias), op, "weight and bias must be float32 or float16");
  require_int32_indexing(op, {img.numel(), tokens.numel(), w.numel()});


  const bool vec4 = patch % 4 == 0 && img.offset % 16 == 0 && w.offset % 16 == 0;
  const int max_tile = ctx.info().is_cpu() ? 16 : 8;
  const int tm = std::min(B * N > 8 ? 16 : 8, max_tile);
  const int tn = std::min(C > 8 ? 16 : C > 4 ? 8 : 4, max_tile);
  SpecConstants sc;
  sc.set(PatchEmbedSpec::LocalSize, 64).set(PatchEmbedSpec::TileM, tm).set(PatchEmbedSpec::TileN, tn)
      .set(PatchEmbedSpec::Patch, patch).set(PatchEmbedSpec::Vec4, vec4 ? 1 : 0);
  const Kernel& k = ctx.kernels().get("patch_embed", sc);
  PatchEmbedPush push{};

  push.B = int32_t(B), push.Cin = int32_t(Cin), push.H = int32_t(H), push.W = int32_t(W);
  push.C = int32_t(C), push.h = int32_t(h), push.w = int32_t(wt);
  push.m_tiles = int32_t(ceil_div(B * N, tm));
  const int64_t tiles = int64_t(push.m_tiles) * ceil_div(C, tn);
  push.tiles = int32_t(tiles);
  const VkFormat fmt = vec4 ? VK_FORMAT_R32G32B32A32_SFLOAT : VK_FORMAT_R32_SFLOAT;
  cs.dispatch(k, {bind(img, fmt), bind(w, param_texel_format(w, vec4)), bind(bias, param_texel_format(bias)), bind(tokens)}, push,
              linear_groups(ctx, tiles, 64),
              "patch_embed " + std::to_string(Cin) + "->" + std::to_string(C) + " " + std::to_string(H) + "x" + std::to_string(W));
}

}  // namespace r3::ops
