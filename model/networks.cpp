#include "model/networks.h"

#include "model/pointmap_normalization.h"

#include <cmath>

#include "runtime/context.h"
#include "runtime/ops/linear.h"
#include "runtime/ops/postprocess.h"

namespace r3 {
namespace {

constexpr const char* kTargetEncoder = "target encoder";
constexpr const char* kReferenceEncoder = "reference encoder";
constexpr const char* kReferenceDecoder = "reference decoder";
constexpr const char* kTargetDecoder = "target decoder";
constexpr const char* kHead = "head";

using KeyList = std::vector<std::pair<std::string, std::vector<int64_t>>>;

void append(KeyList& a, const KeyList& b) { a.insert(a.end(), b.begin(), b.end()); }

void linear_keys(KeyList& k, const std::string& p, int64_t out, int64_t in) {
  k.push_back({p + "weight", {out, in}});
  k.push_back({p + "bias", {out}});
}

ops::LinearOptions with_bias(const DeviceWeights& w, const std::string& p) {
  ops::LinearOptions o;
  o.bias = w.get(p + "bias");
  return o;
}

DeviceTensor new_tensor(Context& ctx, std::vector<int64_t> shape, const std::string& label) {
  return DeviceTensor::create(ctx, std::move(shape), DType::F32, label);
}

HostTensor host_floats(std::vector<int64_t> shape, std::vector<float> v) {
  return HostTensor::from_floats(std::move(shape), std::move(v));
}

void check_shape(const HostTensor& t, const std::vector<int64_t>& want, const char* name) {
  if (t.shape != want)
    throw Error(std::string("input '") + name + "' has shape " + t.shape_str() + ", expected " + shape_string(want));
}

}  // namespace

HostTensor download_host(const DeviceTensor& t, std::vector<int64_t> shape) {
  return host_floats(std::move(shape), t.download());
}

std::vector<std::pair<std::string, KeyList>> network_weight_groups(const NetworkConfig& cfg) {
  std::vector<std::pair<std::string, KeyList>> groups;
  groups.push_back({kTargetEncoder, encoder_weight_keys(EncoderNames::target(), cfg, 3)});
  KeyList dec;
  linear_keys(dec, "decoder_embed.", cfg.dec_dim, cfg.enc_dim);
  for (int i = 0; i < cfg.dec_depth; ++i)
    append(dec, block_weight_keys("dec_blocks." + std::to_string(i) + ".", cfg.dec_dim, cfg.dec_mlp_dim, true));
  dec.push_back({"dec_norm.weight", {cfg.dec_dim}});
  dec.push_back({"dec_norm.bias", {cfg.dec_dim}});
  if (cfg.kind == NetworkKind::DUSt3R) {
    for (int i = 0; i < cfg.dec_depth; ++i)
      append(dec, block_weight_keys("dec_blocks2." + std::to_string(i) + ".", cfg.dec_dim, cfg.dec_mlp_dim, true));
    groups.push_back({kTargetDecoder, dec});
    KeyList heads = head_weight_keys("downstream_head1.", cfg);
    append(heads, head_weight_keys("downstream_head2.", cfg));
    groups.push_back({kHead, heads});
  } else {
    groups.push_back({kReferenceEncoder, encoder_weight_keys(EncoderNames::reference(), cfg, cfg.ref_in_channels)});
    KeyList ref;
    linear_keys(ref, "decoder_embed_ref.", cfg.dec_dim, cfg.enc_dim);
    for (int j = 0; j + 1 < cfg.dec_depth; ++j)
      append(ref, block_weight_keys("dec_blocks_ref." + std::to_string(j) + ".", cfg.dec_dim, cfg.dec_mlp_dim, false));
    groups.push_back({kReferenceDecoder, ref});
    groups.push_back({kTargetDecoder, dec});
    groups.push_back({kHead, head_weight_keys("downstream_head.", cfg)});
  }
  return groups;
}

KeyList network_weight_keys(const NetworkConfig& cfg) {
  KeyList all;
  for (auto& [name, keys] : network_weight_groups(cfg)) append(all, keys);
  return all;
}

NetworkBase::NetworkBase(Context& ctx, const NetworkConfig& cfg, WeightLookup lookup, WeightStorage storage)
    : ctx_(ctx), cfg_(cfg), weights_(ctx, std::move(lookup), storage), ws_(ctx) {
  if (cfg.enc_dim % cfg.enc_heads || cfg.dec_dim % cfg.dec_heads)
    throw Error("model dims are not divisible by the head counts");
  if (cfg.head == HeadKind::Dpt && cfg.dec_depth <= 9)
    throw Error("a DPT head needs dec_depth > 9 (got " + std::to_string(cfg.dec_depth) + ")");
  for (auto& [name, keys] : network_weight_groups(cfg)) weights_.add_group(name, keys);
}

TokenGrid NetworkBase::grid(int64_t batch, int64_t H, int64_t W) const {
  const int P = cfg_.patch_size;
  if (H <= 0 || W <= 0 || H % P || W % P)
    throw Error("image size " + std::to_string(H) + "x" + std::to_string(W) + " is not a multiple of the patch size " +
                std::to_string(P));
  if (batch <= 0) throw Error("empty batch");
  return TokenGrid{batch, H / P, W / P};
}

DeviceTensor NetworkBase::upload_image(const HostTensor& img, const char* label) {
  if (img.shape.size() != 4) throw Error(std::string("input '") + label + "' must be [B, C, H, W], got " + img.shape_str());
  auto v = img.to_float();
  return DeviceTensor::from_floats(ctx_, img.shape, v, label);
}

void NetworkBase::require_stage(const std::vector<std::string>& groups) {
  // Room for the activations still to come: a workspace that has reached its
  // size (from earlier calls) needs little more, a fresh one up to 384 MiB.
  const size_t want = size_t(384) << 20, floor = size_t(64) << 20, have = ws_.bytes();
  weights_.require(groups, std::max(floor, have >= want ? floor : want - have));
  std::string stage;
  for (auto& g : groups) stage += (stage.empty() ? "" : " + ") + g;
  ws_.set_stage(stage);
  // Activations that outgrow the estimate push out weights this stage does not use.
  ws_.set_reclaimer([this, groups] { return weights_.evict_lru_except(groups); });
}

void NetworkBase::stage_begin() { stage_start_ = std::chrono::steady_clock::now(); }

void NetworkBase::stage_end(CommandStream& cs, const std::string& stage) {
  if (!stage_timing_) return;
  cs.submit_and_wait();
  auto now = std::chrono::steady_clock::now();
  stage_ms_[stage] += std::chrono::duration<double, std::milli>(now - stage_start_).count();
  stage_start_ = now;
}

DeviceTensor NetworkBase::encode(const DeviceTensor& img) {
  if (img.shape.size() != 4 || img.shape[1] != 3) throw Error("encode: image must be [B, 3, H, W], got " + img.shape_str());
  auto g = grid(img.shape[0], img.shape[2], img.shape[3]);
  auto out = new_tensor(ctx_, {g.rows(), cfg_.enc_dim}, "encoder features");
  require_stage({kTargetEncoder});
  stage_begin();
  CommandStream cs(ctx_, profiling_, &profile_);
  record_encoder(cs, ctx_, ws_, weights_, EncoderNames::target(), cfg_, g, img, out);
  stage_end(cs, "target encoder");
  cs.submit_and_wait();
  return out;
}

// ---------------------------------------------------------------- DUSt3R

Dust3rNetwork::Dust3rNetwork(Context& ctx, const NetworkConfig& cfg, WeightLookup lookup, WeightStorage storage)
    : NetworkBase(ctx, cfg, std::move(lookup), storage) {
  if (cfg.kind != NetworkKind::DUSt3R) throw Error("not a DUSt3R configuration");
}

TensorMap Dust3rNetwork::forward(const HostTensor& img1, const HostTensor& img2, bool intermediates) {
  if (img1.shape.size() != 4 || img1.shape[1] != 3) throw Error("input 'img1' must be [B, 3, H, W], got " + img1.shape_str());
  check_shape(img2, img1.shape, "img2");
  auto g = grid(img1.shape[0], img1.shape[2], img1.shape[3]);
  // Both views through the shared encoder in one batch of 2B.
  std::vector<float> both = img1.to_float();
  auto v2 = img2.to_float();
  both.insert(both.end(), v2.begin(), v2.end());
  auto imgs = DeviceTensor::from_floats(ctx_, {2 * g.batch, 3, img1.shape[2], img1.shape[3]}, both, "images");
  auto enc = encode(imgs);
  const int64_t M = g.rows(), Ce = cfg_.enc_dim;
  return forward_encoded(enc.view(0, {M, Ce}), enc.view(M * Ce, {M, Ce}), g, intermediates);
}

TensorMap Dust3rNetwork::forward_encoded(const DeviceTensor& enc1, const DeviceTensor& enc2, const TokenGrid& g,
                                         bool intermediates) {
  const int64_t M = g.rows(), Cd = cfg_.dec_dim, D = cfg_.dec_depth;
  const int64_t H = g.h * cfg_.patch_size, W = g.w * cfg_.patch_size;
  require_stage({kTargetDecoder, kHead});
  stage_begin();
  CommandStream cs(ctx_, profiling_, &profile_);
  std::vector<DeviceTensor> dec1{enc1}, dec2{enc2};
  auto f1 = new_tensor(ctx_, {M, Cd}, "dec1_embed"), f2 = new_tensor(ctx_, {M, Cd}, "dec2_embed");
  ops::record_linear(cs, enc1, weights_.linear("decoder_embed.weight"), f1, with_bias(weights_, "decoder_embed."));
  ops::record_linear(cs, enc2, weights_.linear("decoder_embed.weight"), f2, with_bias(weights_, "decoder_embed."));
  const BlockShape shape{cfg_.dec_dim, cfg_.dec_heads, cfg_.rope_base};
  DeviceTensor x1 = f1, x2 = f2;
  for (int64_t i = 0; i < D; ++i) {
    // Simultaneous update: both blocks read the previous layer's outputs.
    auto g1 = new_tensor(ctx_, {M, Cd}, "dec1_" + std::to_string(i + 1));
    auto g2 = new_tensor(ctx_, {M, Cd}, "dec2_" + std::to_string(i + 1));
    record_decoder_block(cs, ctx_, ws_, weights_, "dec_blocks." + std::to_string(i) + ".", shape, g, x1, g, x2, g1);
    record_decoder_block(cs, ctx_, ws_, weights_, "dec_blocks2." + std::to_string(i) + ".", shape, g, x2, g, x1, g2);
    dec1.push_back(g1);
    dec2.push_back(g2);
    x1 = g1;
    x2 = g2;
  }
  auto n1 = new_tensor(ctx_, {M, Cd}, "dec1_norm"), n2 = new_tensor(ctx_, {M, Cd}, "dec2_norm");
  record_norm(cs, ctx_, weights_, "dec_norm.", dec1.back(), n1);
  record_norm(cs, ctx_, weights_, "dec_norm.", dec2.back(), n2);
  dec1.back() = n1;
  dec2.back() = n2;
  stage_end(cs, "decoders");

  TensorMap out;
  DeviceTensor raw[2], pts[2], conf[2];
  for (int v = 0; v < 2; ++v) {
    raw[v] = new_tensor(ctx_, {g.batch, 4, H, W}, "head_raw");
    pts[v] = new_tensor(ctx_, {g.batch, H, W, 3}, "pts3d");
    conf[v] = new_tensor(ctx_, {g.batch, H, W}, "conf");
    record_head(cs, ctx_, ws_, weights_, v == 0 ? "downstream_head1." : "downstream_head2.", cfg_, g,
                v == 0 ? dec1 : dec2, raw[v]);
    ops::record_postprocess(cs, raw[v], pts[v], conf[v]);
  }
  stage_end(cs, "heads");
  cs.submit_and_wait();
  for (int v = 0; v < 2; ++v) {
    const std::string s = std::to_string(v + 1);
    out["pts3d_" + s] = download_host(pts[v], {g.batch, H, W, 3});
    out["conf_" + s] = download_host(conf[v], {g.batch, H, W});
    if (intermediates) {
      const auto& dec = v == 0 ? dec1 : dec2;
      out["enc_" + s] = download_host(dec[0], {g.batch, g.tokens(), cfg_.enc_dim});
      for (int64_t i = 0; i <= D; ++i)
        out["dec" + s + "_" + std::to_string(i)] = download_host(dec[size_t(i)], {g.batch, g.tokens(), dec[size_t(i)].shape.back()});
      out["head_raw_" + s] = download_host(raw[v], {g.batch, 4, H, W});
    }
  }
  return out;
}

// ---------------------------------------------------------------- Regist3R

ReferenceSide ReferenceSide::sample(int64_t i) const {
  ReferenceSide s;
  s.grid = TokenGrid{1, grid.h, grid.w};
  const int64_t N = grid.tokens();
  for (auto& l : layers) s.layers.push_back(l.view(i * N * l.shape[1], {N, l.shape[1]}));
  s.norms = {norms[size_t(i)]};
  if (input.valid()) s.input = input.view(i * input.numel() / input.shape[0], {1, input.shape[1], input.shape[2], input.shape[3]});
  if (enc.valid()) s.enc = enc.view(i * N * enc.shape[1], {N, enc.shape[1]});
  return s;
}

Regist3RNetwork::Regist3RNetwork(Context& ctx, const NetworkConfig& cfg, WeightLookup lookup, WeightStorage storage)
    : NetworkBase(ctx, cfg, std::move(lookup), storage) {
  if (cfg.kind != NetworkKind::Regist3R) throw Error("not a Regist3R configuration");
}

ReferenceSide Regist3RNetwork::reference_side(const HostTensor& img_ref, const HostTensor& pts_ref,
                                              const HostTensor& conf_ref) {
  if (img_ref.shape.size() != 4 || img_ref.shape[1] != 3)
    throw Error("input 'img_ref' must be [B, 3, H, W], got " + img_ref.shape_str());
  const int64_t B = img_ref.shape[0], H = img_ref.shape[2], W = img_ref.shape[3], HW = H * W;
  check_shape(pts_ref, {B, H, W, 3}, "pts_ref");
  check_shape(conf_ref, {B, H, W}, "conf_ref");
  auto g = grid(B, H, W);
  ReferenceSide side;
  side.grid = g;
  // Inference normalisation of the reference pointmap (reference_spec.md §5.4).
  auto img = img_ref.to_float(), pts = pts_ref.to_float(), conf = conf_ref.to_float();
  std::vector<float> pts_n(pts.size());
  side.norms = normalize_pointmaps(pts, int(B), pts_n);
  std::vector<float> in7(static_cast<size_t>(B * 7 * HW));
  for (int64_t b = 0; b < B; ++b) {
    // Channels: 0-2 RGB, 3-5 normalised XYZ (CHW), 6 confidence.
    float* dst = in7.data() + b * 7 * HW;
    const float* P = pts_n.data() + b * HW * 3;
    std::copy(img.begin() + b * 3 * HW, img.begin() + (b + 1) * 3 * HW, dst);
    for (int c = 0; c < 3; ++c)
      for (int64_t p = 0; p < HW; ++p) dst[(3 + c) * HW + p] = P[p * 3 + c];
    std::copy(conf.begin() + b * HW, conf.begin() + (b + 1) * HW, dst + 6 * HW);
  }
  if (cfg_.ref_in_channels != 7) throw Error("reference encoder expects " + std::to_string(cfg_.ref_in_channels) + " channels");
  side.input = DeviceTensor::from_floats(ctx_, {B, 7, H, W}, in7, "ref_input_normalized");
  const int64_t M = g.rows(), Cd = cfg_.dec_dim;
  side.enc = new_tensor(ctx_, {M, cfg_.enc_dim}, "enc_ref");
  require_stage({kReferenceEncoder});
  stage_begin();
  CommandStream cs(ctx_, profiling_, &profile_);
  record_encoder(cs, ctx_, ws_, weights_, EncoderNames::reference(), cfg_, g, side.input, side.enc);
  stage_end(cs, kReferenceEncoder);
  cs.submit_and_wait();
  require_stage({kReferenceDecoder});
  stage_begin();
  side.layers.push_back(new_tensor(ctx_, {M, Cd}, "ref_layer_0"));
  ops::record_linear(cs, side.enc, weights_.linear("decoder_embed_ref.weight"), side.layers[0],
                     with_bias(weights_, "decoder_embed_ref."));
  const BlockShape shape{cfg_.dec_dim, cfg_.dec_heads, cfg_.rope_base};
  for (int j = 0; j + 1 < cfg_.dec_depth; ++j) {
    side.layers.push_back(new_tensor(ctx_, {M, Cd}, "ref_layer_" + std::to_string(j + 1)));
    record_block(cs, ctx_, ws_, weights_, "dec_blocks_ref." + std::to_string(j) + ".", shape, g, side.layers[size_t(j)],
                 side.layers[size_t(j + 1)]);
  }
  stage_end(cs, "reference decoder");
  cs.submit_and_wait();
  return side;
}

TensorMap Regist3RNetwork::forward(const HostTensor& img_ref, const HostTensor& pts_ref, const HostTensor& conf_ref,
                                   const HostTensor& img, bool intermediates) {
  check_shape(img, img_ref.shape, "img");
  auto side = reference_side(img_ref, pts_ref, conf_ref);
  auto enc = encode(upload_image(img, "img"));
  const int64_t B = side.grid.batch, N = side.grid.tokens();
  std::vector<ReferenceSide> samples;
  for (int64_t b = 0; b < B; ++b) samples.push_back(side.sample(b));
  std::vector<const ReferenceSide*> refs;
  std::vector<DeviceTensor> targets;
  for (int64_t b = 0; b < B; ++b) {
    refs.push_back(&samples[size_t(b)]);
    targets.push_back(enc.view(b * N * cfg_.enc_dim, {N, cfg_.enc_dim}));
  }
  auto out = register_targets(refs, targets, intermediates);
  if (intermediates) {
    const int64_t H = img.shape[2], W = img.shape[3];
    out["ref_input_normalized"] = download_host(side.input, {B, 7, H, W});
    out["enc_ref"] = download_host(side.enc, {B, N, cfg_.enc_dim});
  }
  return out;
}

TensorMap Regist3RNetwork::register_targets(const std::vector<const ReferenceSide*>& refs,
                                            const std::vector<DeviceTensor>& targets, bool intermediates) {
  if (refs.empty() || refs.size() != targets.size()) throw Error("register_targets: one reference side per target");
  const int64_t B = int64_t(refs.size());
  const TokenGrid g{B, refs[0]->grid.h, refs[0]->grid.w};
  const int64_t N = g.tokens(), M = g.rows(), Ce = cfg_.enc_dim, Cd = cfg_.dec_dim, D = cfg_.dec_depth;
  const int64_t H = g.h * cfg_.patch_size, W = g.w * cfg_.patch_size;
  for (int64_t b = 0; b < B; ++b) {
    if (refs[size_t(b)]->grid.batch != 1 || refs[size_t(b)]->grid.h != g.h || refs[size_t(b)]->grid.w != g.w ||
        int64_t(refs[size_t(b)]->layers.size()) != D)
      throw Error("register_targets: reference sides must be single samples of the same size");
    if (targets[size_t(b)].numel() != N * Ce) throw Error("register_targets: target features of the wrong size");
  }
  require_stage({kTargetDecoder, kHead});
  stage_begin();
  CommandStream cs(ctx_, profiling_, &profile_);
  // Gather the batch: target features and each reference layer, sample by sample.
  // Per-sample tensors already laid out back to back in one buffer (a batch's
  // own reference side, features encoded as a batch) are used in place;
  // anything else is copied into a batch tensor.
  auto gather = [&](const std::vector<DeviceTensor>& parts, int64_t C, const char* label) -> DeviceTensor {
    bool contiguous = true;
    for (int64_t b = 0; b < B && contiguous; ++b)
      contiguous = parts[size_t(b)].buffer == parts[0].buffer &&
                   parts[size_t(b)].offset == parts[0].offset + VkDeviceSize(b * N * C) * 4;
    if (contiguous) return parts[0].view(0, {M, C});
    auto t = new_tensor(ctx_, {M, C}, label);
    for (int64_t b = 0; b < B; ++b) cs.copy(parts[size_t(b)], t.view(b * N * C, {N, C}));
    return t;
  };
  auto enc = gather(targets, Ce, "enc");
  std::vector<DeviceTensor> R;
  for (int64_t i = 0; i < D; ++i) {
    std::vector<DeviceTensor> layer;
    for (auto* r : refs) layer.push_back(r->layers[size_t(i)]);
    R.push_back(gather(layer, Cd, "ref_layer_batch"));
  }
  std::vector<DeviceTensor> dec{enc};
  auto t = new_tensor(ctx_, {M, Cd}, "dec_embed");
  ops::record_linear(cs, enc, weights_.linear("decoder_embed.weight"), t, with_bias(weights_, "decoder_embed."));
  const BlockShape shape{cfg_.dec_dim, cfg_.dec_heads, cfg_.rope_base};
  for (int64_t i = 0; i < D; ++i) {
    auto o = new_tensor(ctx_, {M, Cd}, "dec_" + std::to_string(i + 1));
    // Target block i cross-attends to reference output i (block 0 to the plain projection).
    record_decoder_block(cs, ctx_, ws_, weights_, "dec_blocks." + std::to_string(i) + ".", shape, g, t, g, R[size_t(i)], o);
    dec.push_back(o);
    t = o;
  }
  auto normed = new_tensor(ctx_, {M, Cd}, "dec_norm");
  record_norm(cs, ctx_, weights_, "dec_norm.", dec.back(), normed);
  dec.back() = normed;
  stage_end(cs, "target decoder");
  auto raw = new_tensor(ctx_, {B, 4, H, W}, "head_raw");
  auto pts = new_tensor(ctx_, {B, H, W, 3}, "pts3d");
  auto conf = new_tensor(ctx_, {B, H, W}, "conf");
  record_head(cs, ctx_, ws_, weights_, "downstream_head.", cfg_, g, dec, raw);
  ops::record_postprocess(cs, raw, pts, conf);
  stage_end(cs, "head");
  cs.submit_and_wait();

  // De-normalise into the world frame: pts * s + m (no +1e-8 here), per sample.
  auto p = pts.download();
  std::vector<PointmapNormalization> norms;
  for (auto* r : refs) norms.push_back(r->norms[0]);
  denormalize_pointmaps(p, norms, p);
  TensorMap out;
  out["pts3d"] = host_floats({B, H, W, 3}, std::move(p));
  out["conf"] = download_host(conf, {B, H, W});
  if (intermediates) {
    for (int64_t i = 0; i <= D; ++i)
      out["dec_" + std::to_string(i)] = download_host(dec[size_t(i)], {B, N, dec[size_t(i)].shape.back()});
    out["enc"] = download_host(enc, {B, N, Ce});
    out["head_raw"] = download_host(raw, {B, 4, H, W});
  }
  return out;
}

}  // namespace r3
