#include "model/networks.h"

#include "model/architecture/pointmap_normalization.h"
#include "model/architecture/weight_names.h"
#include "model/architecture/weight_schema.h"

#include <chrono>
#include <cmath>

#include "runtime/context.h"
#include "runtime/ops/linear.h"
#include "runtime/ops/postprocess.h"

namespace r3 {
namespace {

// y = x W^T + b with the Linear layer under `p` ("decoder_embed.").
void record_linear_layer(CommandStream& cs, const DeviceWeights& w, const std::string& p,
                         const DeviceTensor& x, const DeviceTensor& y) {
  ops::LinearOptions o;
  o.bias = w.get(keys::bias(p));
  ops::record_linear(cs, x, w.linear(keys::weight(p)), y, o);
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

void require_runnable(const ModelDescription& d) {
  if (d.enc_embed_dim % d.enc_num_heads || d.dec_embed_dim % d.dec_num_heads)
    throw Error("model dims are not divisible by the head counts");
  if (d.head_type == ModelDescription::HeadType::Dpt && d.dec_depth <= 9)
    throw Error("a DPT head needs dec_depth > 9 (got " + std::to_string(d.dec_depth) + ")");
  if (d.depth_mode != "exp" || d.conf_mode != "exp" || d.head_out_channels != 4)
    throw Error("unsupported output modes: depth_mode '" + d.depth_mode + "', conf_mode '" + d.conf_mode +
                "' (only the public ('exp', -inf, inf) / ('exp', 1, inf) are implemented)");
  if (!(d.depth_min < -1e300 && d.depth_max > 1e300) || d.conf_min != 1 || !(d.conf_max > 1e300))
    throw Error("unsupported output mode bounds (only depth ('exp', -inf, inf) and conf ('exp', 1, inf))");
}

NetworkBase::NetworkBase(Context& ctx, const ModelDescription& cfg, WeightLookup lookup, WeightStorage storage)
    : ctx_(ctx), cfg_(cfg), weights_(ctx, std::move(lookup), storage), ws_(ctx) {
  require_runnable(cfg);
  weights_.add(weight_schema(cfg));
}

NetworkBase::NetworkBase(Context& ctx, const ModelDescription& cfg, WeightLookup lookup, WeightStorage storage,
                         const std::vector<WeightSpec>& rows)
    : ctx_(ctx), cfg_(cfg), weights_(ctx, std::move(lookup), storage), ws_(ctx) {
  require_runnable(cfg);
  weights_.add(rows);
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

void NetworkBase::run_stage(const std::vector<std::string>& groups, const std::vector<StagePart>& parts) {
  // Room for the activations still to come: a workspace that has reached its
  // size (from earlier calls) needs little more, a fresh one up to 384 MiB.
  const size_t want = size_t(384) << 20, floor = size_t(64) << 20, have = ws_.bytes();
  weights_.require(groups, std::max(floor, have >= want ? floor : want - have));
  std::string stage;
  for (auto& g : groups) stage += (stage.empty() ? "" : " + ") + g;
  ws_.set_stage(stage);
  // Activations that outgrow the estimate push out weights this stage does not use.
  ws_.set_reclaimer([this, groups] { return weights_.evict_lru_except(groups); });

  CommandStream cs(ctx_, profiling_, &profile_);
  auto start = std::chrono::steady_clock::now();
  for (const StagePart& part : parts) {
    part.record(cs);
    if (!stage_timing_) continue;
    cs.submit_and_wait();
    const auto now = std::chrono::steady_clock::now();
    stage_ms_[part.timing_name] += std::chrono::duration<double, std::milli>(now - start).count();
    start = now;
  }
  cs.submit_and_wait();
}

DeviceTensor NetworkBase::encode(const DeviceTensor& img) {
  if (img.shape.size() != 4 || img.shape[1] != 3) throw Error("encode: image must be [B, 3, H, W], got " + img.shape_str());
  auto g = grid(img.shape[0], img.shape[2], img.shape[3]);
  auto out = new_tensor(ctx_, {g.rows(), cfg_.enc_embed_dim}, "encoder features");
  run_stage({kStageTargetEncoder}, {{"target encoder", [&](CommandStream& cs) {
               record_encoder(cs, ws_, weights_, EncoderNames::target(), cfg_, g, img, out);
             }}});
  return out;
}

// ---------------------------------------------------------------- DUSt3R

Dust3rNetwork::Dust3rNetwork(Context& ctx, const ModelDescription& cfg, WeightLookup lookup, WeightStorage storage)
    : NetworkBase(ctx, cfg, std::move(lookup), storage) {
  if (cfg.kind != ModelDescription::Kind::DUSt3R) throw Error("not a DUSt3R configuration");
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
  const int64_t M = g.rows(), Ce = cfg_.enc_embed_dim;
  return forward_encoded(enc.view(0, {M, Ce}), enc.view(M * Ce, {M, Ce}), g, intermediates);
}

TensorMap Dust3rNetwork::forward_encoded(const DeviceTensor& enc1, const DeviceTensor& enc2, const TokenGrid& g,
                                         bool intermediates) {
  const int64_t M = g.rows(), Cd = cfg_.dec_embed_dim, D = cfg_.dec_depth;
  const int64_t H = g.h * cfg_.patch_size, W = g.w * cfg_.patch_size;
  std::vector<DeviceTensor> dec1{enc1}, dec2{enc2};
  DeviceTensor raw[2], pts[2], conf[2];
  auto decoders = [&](CommandStream& cs) {
    auto f1 = new_tensor(ctx_, {M, Cd}, "dec1_embed"), f2 = new_tensor(ctx_, {M, Cd}, "dec2_embed");
    record_linear_layer(cs, weights_, keys::kDecoderEmbed, enc1, f1);
    record_linear_layer(cs, weights_, keys::kDecoderEmbed, enc2, f2);
    const BlockShape shape{cfg_.dec_embed_dim, cfg_.dec_num_heads, cfg_.rope_base};
    DeviceTensor x1 = f1, x2 = f2;
    for (int i = 0; i < D; ++i) {
      // Simultaneous update: both blocks read the previous layer's outputs.
      auto g1 = new_tensor(ctx_, {M, Cd}, "dec1_" + std::to_string(i + 1));
      auto g2 = new_tensor(ctx_, {M, Cd}, "dec2_" + std::to_string(i + 1));
      record_decoder_block(cs, ws_, weights_, keys::indexed(keys::kDecoderBlocks, i), shape, g, x1, g, x2, g1);
      record_decoder_block(cs, ws_, weights_, keys::indexed(keys::kDecoderBlocks2, i), shape, g, x2, g, x1, g2);
      dec1.push_back(g1);
      dec2.push_back(g2);
      x1 = g1;
      x2 = g2;
    }
    auto n1 = new_tensor(ctx_, {M, Cd}, "dec1_norm"), n2 = new_tensor(ctx_, {M, Cd}, "dec2_norm");
    record_norm(cs, weights_, keys::kDecoderNorm, dec1.back(), n1);
    record_norm(cs, weights_, keys::kDecoderNorm, dec2.back(), n2);
    dec1.back() = n1;
    dec2.back() = n2;
  };
  auto heads = [&](CommandStream& cs) {
    for (int v = 0; v < 2; ++v) {
      raw[v] = new_tensor(ctx_, {g.batch, 4, H, W}, "head_raw");
      pts[v] = new_tensor(ctx_, {g.batch, H, W, 3}, "pts3d");
      conf[v] = new_tensor(ctx_, {g.batch, H, W}, "conf");
      record_head(cs, ws_, weights_, v == 0 ? keys::kHead1 : keys::kHead2, cfg_, g, v == 0 ? dec1 : dec2, raw[v]);
      ops::record_postprocess(cs, raw[v], pts[v], conf[v]);
    }
  };
  run_stage({kStageTargetDecoder, kStageHead}, {{"decoders", decoders}, {"heads", heads}});

  TensorMap out;
  for (int v = 0; v < 2; ++v) {
    const std::string s = std::to_string(v + 1);
    out["pts3d_" + s] = download_host(pts[v], {g.batch, H, W, 3});
    out["conf_" + s] = download_host(conf[v], {g.batch, H, W});
    if (intermediates) {
      const auto& dec = v == 0 ? dec1 : dec2;
      out["enc_" + s] = download_host(dec[0], {g.batch, g.tokens(), cfg_.enc_embed_dim});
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

Regist3RNetwork::Regist3RNetwork(Context& ctx, const ModelDescription& cfg, WeightLookup lookup, WeightStorage storage)
    : NetworkBase(ctx, cfg, std::move(lookup), storage) {
  if (cfg.kind != ModelDescription::Kind::Regist3R) throw Error("not a Regist3R configuration");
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
  // Normalise the reference pointmap as Regist3R.inference does (model/architecture/pointmap_normalization.h).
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
  const int64_t M = g.rows(), Cd = cfg_.dec_embed_dim;
  side.enc = new_tensor(ctx_, {M, cfg_.enc_embed_dim}, "enc_ref");
  run_stage({kStageReferenceEncoder}, {{"reference encoder", [&](CommandStream& cs) {
               record_encoder(cs, ws_, weights_, EncoderNames::reference(), cfg_, g, side.input, side.enc);
             }}});
  run_stage({kStageReferenceDecoder}, {{"reference decoder", [&](CommandStream& cs) {
               side.layers.push_back(new_tensor(ctx_, {M, Cd}, "ref_layer_0"));
               record_linear_layer(cs, weights_, keys::kRefDecoderEmbed, side.enc, side.layers[0]);
               const BlockShape shape{cfg_.dec_embed_dim, cfg_.dec_num_heads, cfg_.rope_base};
               for (int j = 0; j + 1 < cfg_.dec_depth; ++j) {
                 side.layers.push_back(new_tensor(ctx_, {M, Cd}, "ref_layer_" + std::to_string(j + 1)));
                 record_block(cs, ws_, weights_, keys::indexed(keys::kRefDecoderBlocks, j), shape, g,
                              side.layers[size_t(j)], side.layers[size_t(j + 1)]);
               }
             }}});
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
    targets.push_back(enc.view(b * N * cfg_.enc_embed_dim, {N, cfg_.enc_embed_dim}));
  }
  auto out = register_targets(refs, targets, intermediates);
  if (intermediates) {
    const int64_t H = img.shape[2], W = img.shape[3];
    out["ref_input_normalized"] = download_host(side.input, {B, 7, H, W});
    out["enc_ref"] = download_host(side.enc, {B, N, cfg_.enc_embed_dim});
  }
  return out;
}

TensorMap Regist3RNetwork::register_targets(const std::vector<const ReferenceSide*>& refs,
                                            const std::vector<DeviceTensor>& targets, bool intermediates) {
  if (refs.empty() || refs.size() != targets.size()) throw Error("register_targets: one reference side per target");
  const int64_t B = int64_t(refs.size());
  const TokenGrid g{B, refs[0]->grid.h, refs[0]->grid.w};
  const int64_t N = g.tokens(), M = g.rows(), Ce = cfg_.enc_embed_dim, Cd = cfg_.dec_embed_dim, D = cfg_.dec_depth;
  const int64_t H = g.h * cfg_.patch_size, W = g.w * cfg_.patch_size;
  for (int64_t b = 0; b < B; ++b) {
    if (refs[size_t(b)]->grid.batch != 1 || refs[size_t(b)]->grid.h != g.h || refs[size_t(b)]->grid.w != g.w ||
        int64_t(refs[size_t(b)]->layers.size()) != D)
      throw Error("register_targets: reference sides must be single samples of the same size");
    if (targets[size_t(b)].numel() != N * Ce) throw Error("register_targets: target features of the wrong size");
  }
  std::vector<DeviceTensor> dec;
  DeviceTensor enc, raw, pts, conf;
  auto decoder = [&](CommandStream& cs) {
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
    enc = gather(targets, Ce, "enc");
    std::vector<DeviceTensor> R;
    for (int64_t i = 0; i < D; ++i) {
      std::vector<DeviceTensor> layer;
      for (auto* r : refs) layer.push_back(r->layers[size_t(i)]);
      R.push_back(gather(layer, Cd, "ref_layer_batch"));
    }
    dec = {enc};
    auto t = new_tensor(ctx_, {M, Cd}, "dec_embed");
    record_linear_layer(cs, weights_, keys::kDecoderEmbed, enc, t);
    const BlockShape shape{cfg_.dec_embed_dim, cfg_.dec_num_heads, cfg_.rope_base};
    for (int i = 0; i < D; ++i) {
      auto o = new_tensor(ctx_, {M, Cd}, "dec_" + std::to_string(i + 1));
      // Target block i cross-attends to reference output i (block 0 to the plain projection).
      record_decoder_block(cs, ws_, weights_, keys::indexed(keys::kDecoderBlocks, i), shape, g, t, g,
                           R[size_t(i)], o);
      dec.push_back(o);
      t = o;
    }
    auto normed = new_tensor(ctx_, {M, Cd}, "dec_norm");
    record_norm(cs, weights_, keys::kDecoderNorm, dec.back(), normed);
    dec.back() = normed;
  };
  auto head = [&](CommandStream& cs) {
    raw = new_tensor(ctx_, {B, 4, H, W}, "head_raw");
    pts = new_tensor(ctx_, {B, H, W, 3}, "pts3d");
    conf = new_tensor(ctx_, {B, H, W}, "conf");
    record_head(cs, ws_, weights_, keys::kHead, cfg_, g, dec, raw);
    ops::record_postprocess(cs, raw, pts, conf);
  };
  run_stage({kStageTargetDecoder, kStageHead}, {{"target decoder", decoder}, {"head", head}});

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
