#include "model/architecture/weight_schema.h"

#include "model/architecture/weight_names.h"

namespace r3 {

const char* weight_layout_name(WeightLayout l) {
  switch (l) {
    case WeightLayout::Linear: return "linear";
    case WeightLayout::Conv2d: return "conv2d";
    case WeightLayout::Plain: break;
  }
  return "plain";
}

namespace {

using keys::bias;
using keys::weight;

// Appends rows under the current stage and part.
class TableBuilder {
 public:
  explicit TableBuilder(std::vector<WeightSpec>& rows) : rows_(rows) {}
  void at(const char* stage, const char* part) {
    stage_ = stage;
    part_ = part;
  }
  void add(const std::string& key, std::vector<int64_t> shape, WeightLayout layout = WeightLayout::Plain) {
    rows_.push_back({key, std::move(shape), stage_, layout, part_});
  }
  void linear(const std::string& p, int64_t out, int64_t in) {
    add(weight(p), {out, in}, WeightLayout::Linear);
    add(bias(p), {out});
  }
  void norm(const std::string& p, int64_t c) {
    add(weight(p), {c});
    add(bias(p), {c});
  }
  void conv(const std::string& p, int64_t out, int64_t in, int64_t k, bool has_bias = true) {
    add(weight(p), {out, in, k, k}, WeightLayout::Conv2d);
    if (has_bias) add(bias(p), {out});
  }

 private:
  std::vector<WeightSpec>& rows_;
  std::string stage_, part_;
};

// An encoder Block (self-attention, MLP) or a DecoderBlock (with cross-attention to a memory).
void block(TableBuilder& t, const std::string& p, int64_t c, int64_t mlp, bool decoder) {
  t.norm(p + keys::kNorm1, c);
  t.linear(p + keys::kQkv, 3 * c, c);
  t.linear(p + keys::kAttnProj, c, c);
  if (decoder) {
    for (const char* n : {keys::kCrossQ, keys::kCrossK, keys::kCrossV, keys::kCrossProj}) t.linear(p + n, c, c);
    t.norm(p + keys::kNorm2, c);
    t.norm(p + keys::kNorm3, c);
    t.norm(p + keys::kNormY, c);
  } else {
    t.norm(p + keys::kNorm2, c);
  }
  t.linear(p + keys::kFc1, mlp, c);
  t.linear(p + keys::kFc2, c, mlp);
}

void encoder(TableBuilder& t, const ModelDescription& d, const EncoderNames& n, int64_t in_channels) {
  const int64_t E = d.enc_embed_dim, P = d.patch_size;
  // The patch embedding reads its filter in PyTorch layout (ops::record_patch_embed).
  t.add(weight(n.patch_embed), {E, in_channels, P, P});
  t.add(bias(n.patch_embed), {E});
  for (int i = 0; i < d.enc_depth; ++i) block(t, n.block(i), E, d.enc_mlp_dim, false);
  t.norm(n.norm, E);
}

void head(TableBuilder& t, const ModelDescription& d, const std::string& prefix) {
  const int64_t C = d.head_out_channels, E = d.enc_embed_dim, D = d.dec_embed_dim;
  if (d.head_type == ModelDescription::HeadType::Linear) {
    t.linear(prefix + keys::kLinearHeadProj, C * d.patch_size * d.patch_size, D);
    return;
  }
  const DptNames n(prefix);
  const auto& L = d.dpt_layer_dims;
  const int64_t F = d.dpt_feature_dim;
  // Hook 0 reads the encoder output, the others decoder blocks. ConvTranspose
  // filters are [in, out, k, k] and read in PyTorch layout (ops::record_conv_transpose).
  t.conv(n.act_postprocess(0, 0), L[0], E, 1);
  t.add(weight(n.act_postprocess(0, 1)), {L[0], L[0], 4, 4});
  t.add(bias(n.act_postprocess(0, 1)), {L[0]});
  t.conv(n.act_postprocess(1, 0), L[1], D, 1);
  t.add(weight(n.act_postprocess(1, 1)), {L[1], L[1], 2, 2});
  t.add(bias(n.act_postprocess(1, 1)), {L[1]});
  t.conv(n.act_postprocess(2, 0), L[2], D, 1);
  t.conv(n.act_postprocess(3, 0), L[3], D, 1);
  t.conv(n.act_postprocess(3, 1), L[3], L[3], 3);
  for (int k = 0; k < 4; ++k) t.conv(n.layer_rn(k + 1), F, L[size_t(k)], 3, /*has_bias=*/false);
  for (int level = 1; level <= 4; ++level) {
    t.conv(n.out_conv(level), F, F, 1);
    for (int unit = 1; unit <= 2; ++unit)
      for (int c = 1; c <= 2; ++c) t.conv(n.rcu_conv(level, unit, c), F, F, 3);
  }
  t.conv(n.head(0), d.dpt_head_mid_dim, F, 3);
  t.conv(n.head(2), d.dpt_last_dim, d.dpt_head_mid_dim, 3);
  t.conv(n.head(4), C, d.dpt_last_dim, 1);
}

}  // namespace

std::vector<WeightSpec> weight_schema(const ModelDescription& d) {
  std::vector<WeightSpec> rows;
  TableBuilder t(rows);
  const int64_t E = d.enc_embed_dim, D = d.dec_embed_dim;
  const bool regist3r = d.kind == ModelDescription::Kind::Regist3R;
  t.at(kStageTargetEncoder, "encoder");
  encoder(t, d, EncoderNames::target(), 3);
  if (regist3r) {
    t.at(kStageReferenceEncoder, "ref_encoder");
    encoder(t, d, EncoderNames::reference(), d.ref_in_channels);
  }
  t.at(kStageTargetDecoder, "decoder");
  t.linear(keys::kDecoderEmbed, D, E);
  for (int i = 0; i < d.dec_depth; ++i) block(t, keys::indexed(keys::kDecoderBlocks, i), D, d.dec_mlp_dim, true);
  t.norm(keys::kDecoderNorm, D);
  if (regist3r) {
    // Reference block j produces the memory of target block j + 1: one fewer than the target's.
    t.at(kStageReferenceDecoder, "ref_decoder");
    t.linear(keys::kRefDecoderEmbed, D, E);
    for (int j = 0; j + 1 < d.dec_depth; ++j)
      block(t, keys::indexed(keys::kRefDecoderBlocks, j), D, d.dec_mlp_dim, false);
    t.at(kStageHead, "head");
    head(t, d, keys::kHead);
  } else {
    t.at(kStageTargetDecoder, "decoder2");
    for (int i = 0; i < d.dec_depth; ++i) block(t, keys::indexed(keys::kDecoderBlocks2, i), D, d.dec_mlp_dim, true);
    t.at(kStageHead, "head1");
    head(t, d, keys::kHead1);
    t.at(kStageHead, "head2");
    head(t, d, keys::kHead2);
  }
  return rows;
}

std::vector<WeightSpec> weight_schema_stage(const ModelDescription& d, const std::string& stage) {
  std::vector<WeightSpec> rows;
  for (auto& r : weight_schema(d))
    if (r.stage == stage) rows.push_back(r);
  return rows;
}

}  // namespace r3
