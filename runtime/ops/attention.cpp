#include "runtime/ops/attention.h"

#include <cmath>
#include <memory>

#include "runtime/ops/attention_shader.h"
#include "runtime/ops/kernel_tuner.h"
#include "runtime/ops/op_util.h"

namespace r3::ops {

namespace {

AttentionParams heads_params(int64_t batch, int64_t nq, int64_t nk, int64_t heads, int64_t head_dim) {
  AttentionParams a;
  a.batch = batch;
  a.num_heads = heads;
  a.head_dim = head_dim;
  a.nq = nq;
  a.nk = nk;
  a.scale = 1.0f / std::sqrt(float(head_dim));
  return a;
}

}  // namespace

AttentionParams self_attention_params(int64_t batch, int64_t tokens, int64_t heads, int64_t head_dim) {
  AttentionParams a = heads_params(batch, tokens, tokens, heads, head_dim);
  const int64_t C = heads * head_dim;
  a.q_stride = a.k_stride = a.v_stride = 3 * C;
  a.q_offset = 0;
  a.k_offset = C;
  a.v_offset = 2 * C;
  return a;
}

AttentionParams cross_attention_params(int64_t batch, int64_t nq, int64_t nk, int64_t heads, int64_t head_dim) {
  AttentionParams a = heads_params(batch, nq, nk, heads, head_dim);
  a.q_stride = a.k_stride = a.v_stride = heads * head_dim;
  a.q_offset = a.k_offset = a.v_offset = 0;
  return a;
}

std::string attention_shape_class(const AttentionParams& a) {

  auto s = [](int64_t x) { return std::to_string(x); };
  return "attention B=" + s(a.batch) + " heads=" + s(a.num_heads) + " nq=" + s(a.nq) + " nk=" + s(a.nk) + " d=" +
         s(a.head_dim);
}

std::vector<KernelConfig> attention_candidates(const DeviceInfo&) {
  // Few: each tiling JIT-compiles for seconds on lavapipe (16 x 4 the longest).
  std::vector<KernelConfig> out;
  for (auto [tq, kb] : {std::pair{16, 4}, {8, 4}, {8, 8}, {4, 8}})
    out.push_back(KernelConfig().set("tq", tq).set("kb", kb));
  return out;
}

AttentionParams with_attention_config(AttentionParams a, const KernelConfig& c) {
  a.queries_per_invocation = c.get("tq", 16);
  a.key_block = c.get("kb", 4);
  return a;
}

void record_attention(CommandStream& cs, const DeviceTensor& q, const DeviceTensor& k,
                      const DeviceTensor& v, const DeviceTensor& out, const AttentionParams& params) {
  Context& ctx = cs.context();
  const std::string op = "attention";
  AttentionParams a = params;
  if (!a.queries_per_invocation && !a.key_block) {
    // Tuned on scratch copies of q, k, v and out (of the same shapes).
    auto c = tuned_config(ctx, attention_shape_class(a), attention_candidates(ctx.info()), [&]() -> ConfigRecorder {
      auto sq = std::make_shared<DeviceTensor>(tuning_scratch(ctx, q.shape, "tuning q"));
      auto sk = &k == &q ? sq : std::make_shared<DeviceTensor>(tuning_scratch(ctx, k.shape, "tuning k"));
      auto sv = &v == &q ? sq : &v == &k ? sk : std::make_shared<DeviceTensor>(tuning_scratch(ctx, v.shape, "tuning v"));
      auto so = std::make_shared<DeviceTensor>(DeviceTensor::create(ctx, out.shape, DType::F32, "tuning out"));
      return [=](CommandStream& s, const KernelConfig& cfg) {
        record_attention(s, *sq
, *sk, *sv, *so, with_attention_config(params, cfg));
      };
    });
    a = with_attention_config(a, c ? *c : KernelConfig());
  }
  auto s = [](int64_t x) { return std::to_string(x); };
  require(a.batch > 0 && a.num_heads > 0 && a.nq > 0 && a.nk > 0, op,
          "batch, num_heads, nq and nk must be positive (got " + s(a.batch) + ", " + s(a.num_heads) + ", " + s(a.nq) +
              ", " + s(a.nk) + ")");
  require(a.head_dim > 0 && a.head_dim % 4 == 0 && a.head_dim <= 256, op,
          "head_dim " + s(a.head_dim) + " must be a multiple of 4 in [4, 256]");
  require(std::isfinite(a.scale), op, "scale must be finite");
  require(a.queries_per_invocation >= 1 && a.queries_per_invocation <= 32 && a.key_block >= 1 && a.key_block <= 16, op,
          "queries_per_invocation must be in [1, 32] and key_block in [1, 16]");
  const int64_t HD = a.num_heads * a.head_dim;
  struct Operand {
    const char* name;
    const DeviceTensor& t;
    int64_t rows, stride, offset;
  };
  for (const Operand& o : {Operand{"q", q, a.batch * a.nq, a.q_stride, a.q_offset},
                           Operand{"k", k, a.batch * a.nk, a.k_stride, a.k_offset},
                           Operand{"v", v, a.batch * a.nk, a.v_stride, a.v_offset}}) {
    const std::string n = o.name;
    require_float32(op, {&o.t}, n + ": float32 tensors");
    require(o.offset >= 0 && o.offset + HD <= o.stride, op,
            n + ": columns [" + s(o.offset) + ", +" + s(HD) + ") exceed the row stride " + s(o.stride));
    require(o.stride % 4 == 0 && o.offset % 4 == 0 && o.t.offset % 16 == 0, op,
            n + ": stride " + s(o.stride) + " and offset " + s(o.offset) +
                " must be multiples of 4 and the tensor 16-byte aligned");
    require(o.t.numel() >= (o.rows - 1) * o.stride + o.offset + HD, op,
            n + ": tensor " + o.t.shape_str() + " is smaller than " + s(o.rows) + " rows of stride " + s(o.stride));
    require_int32_indexing(op, {o.rows * o.stride}, n + ": tensor");
  }
  require(out.dtype == DType::F32 && out.numel() == a.batch * a.nq * HD, op,
          "output " + out.shape_str() + " must hold [" + s(a.batch * a.nq) + ", " + s(HD) + "] floats");
  require_no_overlap(op, out, {&q, &k, &v});
  require_int32_indexing(op, {a.batch * a.nq * HD}, "output");

  require(out.offset % 16 == 0, op, "output must start at a 16-byte aligned offset");

  const int tq = a.queries_per_invocation;
  SpecConstants sc;
  sc.set(AttentionSpec::LocalSize, 64).set(AttentionSpec::QueriesPerInvocation, tq)
      .set(AttentionSpec::KeyBlock, a.key_block).set(AttentionSpec::HeadDim, int32_t(a.head_dim));
  const Kernel& kernel = ctx.kernels().get("attention", sc);
  const int64_t groups = ceil_div(a.nq, tq);
  const AttentionPush push{int32_t(a.batch), int32_t(a.num_heads), int32_t(a.nq), int32_t(a.nk),
                           int32_t(a.q_stride / 4), int32_t(a.q_offset / 4), int32_t(a.k_stride / 4),
                           int32_t(a.k_offset / 4), int32_t(a.v_stride / 4), int32_t(a.v_offset / 4),
                           int32_t(groups), float(double(a.scale) * 1.4426950408889634)};

  const VkFormat f = VK_FORMAT_R32G32B32A32_SFLOAT;
  cs.dispatch(kernel, {bind(q, f), bind(k, f), bind(v, f), bind(out)}, push,
              linear_groups(ctx, a.batch * a.num_heads * groups, 64),
              "attention " + s(a.batch) + "x" + s(a.num_heads) + "x" + s(a.nq) + "x" + s(a.nk) + "x" + s(a.head_dim) +
                  " [tq=" + s(tq) + " kb=" + s(a.key_block) + "]");
}

}  // namespace r3::ops
