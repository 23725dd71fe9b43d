#include "runtime/ops/shader_contracts.h"

#include <initializer_list>

#include "runtime/kernel.h"
#include "runtime/ops/attention_shader.h"
#include "runtime/ops/conv2d_shader.h"
#include "runtime/ops/conv_transpose_shader.h"
#include "runtime/ops/crop_shader.h"
#include "runtime/ops/elementwise_shader.h"
#include "runtime/ops/layer_norm_shader.h"
#include "runtime/ops/linear_shader.h"
#include "runtime/ops/patch_embed_shader.h"
#include "runtime/ops/pixel_shuffle_shader.h"
#include "runtime/ops/postprocess_shader.h"
#include "runtime/ops/relu_shader.h"
#include "runtime/ops/rope2d_shader.h"
#include "runtime/ops/tokens_to_nchw_shader.h"
#include "runtime/ops/upsample_bilinear_shader.h"
#include "runtime/spirv_reflect.h"

namespace r3::ops {
namespace {

template <PushConstantBlock Push, SpecId Spec>
ShaderContract contract(const char* shader, const char* push_struct, std::initializer_list<Spec> ids) {
  ShaderContract c{shader, push_struct, uint32_t(sizeof(Push)), {}};
  for (Spec id : ids) c.spec_ids.insert(uint32_t(id));
  return c;
}

std::string id_list(const std::set<uint32_t>& ids) {
  std::string s;
  for (uint32_t id : ids) {
    if (!s.empty()) s += ", ";
    s += std::to_string(id);
  }
  return "{" + s + "}";
}

}  // namespace

const std::vector<ShaderContract>& shader_contracts() {
  using A = AttentionSpec;
  using C2 = Conv2dSpec;
  using CT = ConvTransposeSpec;
  using G = GemmSpec;
  using GT = GemmTiledSpec;
  using GS = GemmSmemSpec;
  using LN = LayerNormSpec;
  using PE = PatchEmbedSpec;
  using U = UpsampleBilinearSpec;
  static const std::vector<ShaderContract> table = {
      contract<AddPush>("add", "AddPush", {AddSpec::LocalSize, AddSpec::Vec4, AddSpec::TexelsPerInvocation}),
      contract<AttentionPush>("attention", "AttentionPush",
                              {A::LocalSize, A::QueriesPerInvocation, A::KeyBlock, A::HeadDim}),
      contract<Conv2dPush>("conv2d", "Conv2dPush",
                           {C2::LocalSize, C2::TileCout, C2::TilePixels, C2::KernelH, C2::KernelW, C2::Stride, C2::Pad,
                            C2::Vec4Input, C2::Interleave, C2::Vec4Output}),
      contract<ConvWeightPackPush>("conv_weight_pack", "ConvWeightPackPush", {ConvWeightPackSpec::LocalSize}),
      contract<ConvTransposePush>("conv_transpose", "ConvTransposePush", {CT::LocalSize, CT::TileCout, CT::TilePixels}),
      contract<CropPush>("crop", "CropPush", {CropSpec::LocalSize}),
      contract<GemmPush>("gemm", "GemmPush",
                         {G::LocalSize, G::TileM, G::TileN, G::Vec4, G::HasBias, G::Activation, G::HasResidual}),
      contract<GemmTiledPush>("gemm_tiled", "GemmTiledPush",
                              {GT::LocalSize, GT::TileM, GT::TileN, GT::Vec4Input, GT::PackedWeight, GT::Interleave,
                               GT::Activation, GT::Vec4Output, GT::UnrollActivation}),
      contract<GemmSmemPush>("gemm_smem", "GemmSmemPush",
                             {GS::LocalSize, GS::BlockM, GS::BlockN, GS::BlockK, GS::TileM, GS::TileN, GS::Vec4Input,
                              GS::PackedWeight, GS::Activation}),
      contract<LinearWeightPackPush>("linear_weight_pack", "LinearWeightPackPush", {LinearWeightPackSpec::LocalSize}),
      contract<LayerNormPush>("layer_norm", "LayerNormPush", {LN::LocalSize, LN::Vec4}),
      contract<LayerNormPush>("layer_norm_subgroup", "LayerNormPush", {LN::LocalSize, LN::Vec4}),
      contract<PatchEmbedPush>("patch_embed", "PatchEmbedPush",
                               {PE::LocalSize, PE::TileM, PE::TileN, PE::Patch, PE::Vec4}),
      contract<PixelShufflePush>("pixel_shuffle", "PixelShufflePush", {PixelShuffleSpec::LocalSize}),
      contract<PostprocessPush>("postprocess", "PostprocessPush", {PostprocessSpec::LocalSize}),
      contract<ReluPush>("relu", "ReluPush", {ReluSpec::LocalSize, ReluSpec::Vec4}),
      contract<Rope2dPush>("rope2d", "Rope2dPush", {Rope2dSpec::LocalSize, Rope2dSpec::Vec4}),
      contract<TokensToNchwPush>("tokens_to_nchw", "TokensToNchwPush",
                                 {TokensToNchwSpec::LocalSize, TokensToNchwSpec::TilePixels}),
      contract<UpsampleBilinearPush>("upsample_bilinear", "UpsampleBilinearPush",
                                     {U::OutputsPerInvocation, U::Vec4Output}),
  };
  return table;
}

std::string check_shader_contract(const ShaderContract& c) {
  const auto code = embedded_shader(c.shader);
  if (code.empty()) return "no embedded shader named '" + c.shader + "'";
  const ShaderInterface iface = reflect_spirv(code, c.shader);
  std::string why;
  if (iface.push_constant_bytes != c.push_bytes)
    why = "shader " + c.shader + " declares a " + std::to_string(iface.push_constant_bytes) +
          "-byte push-constant block, " + c.push_struct + " is " + std::to_string(c.push_bytes) + " bytes";
  if (iface.spec_ids != c.spec_ids)
    why += std::string(why.empty() ? "" : "; ") + "shader " + c.shader + " declares specialization ids " +
           id_list(iface.spec_ids) + ", its enum names " + id_list(c.spec_ids);
  return why;
}

}  // namespace r3::ops
