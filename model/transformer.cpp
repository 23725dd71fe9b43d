#include "model/transformer.h"

#include <algorithm>
#include <cmath>

#include "model/architecture/weight_names.h"
#include "runtime/ops/attention.h"
#include "runtime/ops/layer_norm.h"
#include "runtime/ops/linear.h"
#include "runtime/ops/rope2d.h"

namespace r3 {

void record_norm(CommandStream& cs, const DeviceWeights& w, const std::string& prefix,
                 const DeviceTensor& x, const DeviceTensor& y) {
  ops::record_layer_norm(cs, x, w.get(keys::weight(prefix)), w.get(keys::bias(prefix)), y, kLayerNormEps);
}

namespace {

ops::LinearOptions bias_of(const DeviceWeights& w, const std::string& prefix) {
  ops::LinearOptions o;
  o.bias = w.get(keys::bias(prefix));
  return o;
}

const ops::PackedLinearWeight& linear_of(const DeviceWeights& w, const std::string& prefix) {
  return w.linear(keys::weight(prefix));
}

ops::RopeParams rope_params(Workspace& ws, const TokenGrid& g, int64_t row_stride, int64_t col_offset,
                            int64_t heads, const BlockShape& s) {
  ops::RopeParams r;
  r.table = &ws.rope_table(std::max(g.h, g.w), s.head_dim(), s.rope_base);
  r.batch = g.batch;
  r.tokens_per_image = g.tokens();
  r.grid_w = g.w;
  r.row_stride = row_stride;
  r.col_offset = col_offset;
  r.num_heads = heads;
  r.head_dim = s.head_dim();
  r.base = s.rope_base;
  return r;
}

// x_out = x_in + proj(SelfAttention(norm(x_in))), norm weights under `norm`.
void record_self_attention(CommandStream& cs, Workspace& ws, const DeviceWeights& w,
                           const std::string& prefix, const std::string& norm, const BlockShape& s,
                           const TokenGrid& g, const DeviceTensor& x_in, const DeviceTensor& x_out) {
  const int64_t M = g.rows(), C = s.dim;
  auto xn = ws.get("norm", {M, C});
  record_norm(cs, w, prefix + norm, x_in, xn);
  auto qkv = ws.get("qkv", {M, 3 * C});
  ops::record_linear(cs, xn, linear_of(w, prefix + keys::kQkv), qkv, bias_of(w, prefix + keys::kQkv));
  // q and k are adjacent column ranges [0, C) and [C, 2C): one RoPE pass over 2 x heads.
  ops::record_rope2d(cs, qkv, rope_params(ws, g, 3 * C, 0, 2 * s.heads, s));
  auto att = ws.get("attn", {M, C});
  ops::record_attention(cs, qkv, qkv, qkv, att, ops::self_attention_params(g.batch, g.tokens(), s.heads, s.head_dim()));
  auto o = bias_of(w, prefix + keys::kAttnProj);
  o.residual = x_in;
  ops::record_linear(cs, att, linear_of(w, prefix + keys::kAttnProj), x_out, o);
}

// x_out = x_in + fc2(GELU(fc1(norm(x_in)))).
void record_mlp(CommandStream& cs, Workspace& ws, const DeviceWeights& w, const std::string& prefix,
                const std::string& norm, const BlockShape& s, int64_t M, const DeviceTensor& x_in,
                const DeviceTensor& x_out) {
  const int64_t C = s.dim;
  auto xn = ws.get("norm", {M, C});
  record_norm(cs, w, prefix + norm, x_in, xn);
  const auto& fc1 = linear_of(w, prefix + keys::kFc1);
  auto hidden = ws.get("hidden", {M, fc1.n});
  auto o1 = bias_of(w, prefix + keys::kFc1);
  o1.activation = ops::Activation::Gelu;
  ops::record_linear(cs, xn, fc1, hidden, o1);
  auto o2 = bias_of(w, prefix + keys::kFc2);
  o2.residual = x_in;
  ops::record_linear(cs, hidden, linear_of(w, prefix + keys::kFc2), x_out, o2);
}

}  // namespace

void record_block(CommandStream& cs, Workspace& ws, const DeviceWeights& w, const std::string& prefix,
                  const BlockShape& s, const TokenGrid& g, const DeviceTensor& x_in, const DeviceTensor& x_out) {
  auto mid = ws.get("residual_a", {g.rows(), s.dim});
  record_self_attention(cs, ws, w, prefix, keys::kNorm1, s, g, x_in, mid);
  record_mlp(cs, ws, w, prefix, keys::kNorm2, s, g.rows(), mid, x_out);
}

void record_decoder_block(CommandStream& cs, Workspace& ws, const DeviceWeights& w,
                          const std::string& prefix, const BlockShape& s, const TokenGrid& xg,
                          const DeviceTensor& x_in, const TokenGrid& yg, const DeviceTensor& y,
                          const DeviceTensor& x_out) {
  const int64_t M = xg.rows(), Mk = yg.rows(), C = s.dim;
  auto x1 = ws.get("residual_a", {M, C});
  record_self_attention(cs, ws, w, prefix, keys::kNorm1, s, xg, x_in, x1);

  // Cross-attention: queries from norm2(x1), keys and values from norm_y(y).
  auto yn = ws.get("norm_y", {Mk, C});
  record_norm(cs, w, prefix + keys::kNormY, y, yn);
  auto xn = ws.get("norm", {M, C});
  record_norm(cs, w, prefix + keys::kNorm2, x1, xn);
  auto q = ws.get("q", {M, C}), k = ws.get("k", {Mk, C}), v = ws.get("v", {Mk, C});
  ops::record_linear(cs, xn, linear_of(w, prefix + keys::kCrossQ), q, bias_of(w, prefix + keys::kCrossQ));
  ops::record_linear(cs, yn, linear_of(w, prefix + keys::kCrossK), k, bias_of(w, prefix + keys::kCrossK));
  ops::record_linear(cs, yn, linear_of(w, prefix + keys::kCrossV), v, bias_of(w, prefix + keys::kCrossV));
  ops::record_rope2d(cs, q, rope_params(ws, xg, C, 0, s.heads, s));
  ops::record_rope2d(cs, k, rope_params(ws, yg, C, 0, s.heads, s));
  auto att = ws.get("attn", {M, C});
  ops::record_attention(cs, q, k, v, att,
                        ops::cross_attention_params(xg.batch, xg.tokens(), yg.tokens(), s.heads, s.head_dim()));

  auto x2 = ws.get("residual_b", {M, C});
  auto o = bias_of(w, prefix + keys::kCrossProj);
  o.residual = x1;
  ops::record_linear(cs, att, linear_of(w, prefix + keys::kCrossProj), x2, o);

  record_mlp(cs, ws, w, prefix, keys::kNorm3, s, M, x2, x_out);
}

}  // namespace r3
