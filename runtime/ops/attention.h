#pragma once
// Fused multi-head attention softmax(Q K^T * scale) V for self- and
// cross-attention, reading q, k and v in the row layouts the GEMMs write.
#include <string>
#include <vector>

#include "runtime/command_stream.h"
#include "runtime/context.h"
#include "runtime/tuning.h"

namespace r3::ops {

struct AttentionParams {
  int64_t batch = 1, num_heads = 0, head_dim = 0;
  int64_t nq = 0, nk = 0;  // queries and keys per batch item
  // Query i of batch b, head h, dim d is q[(b*nq + i)*q_stride + q_offset + h*head_dim + d];
  // k and v likewise with nk rows. Self-attention on a fused qkv [B*N, 3C]:
  // the same tensor three times, strides 3C, offsets 0, C, 2C.
  int64_t q_stride = 0, q_offset = 0;
  int64_t k_stride = 0, k_offset = 0;
  int64_t v_stride = 0, v_offset = 0;
  float scale = 0.f;  // applied to the dot products (croco: head_dim^-0.5)
  // Tuning: queries per invocation and keys per block (spec constants; each
  // (tiling, head_dim) is its own pipeline). On lavapipe 16 x 4 was fastest
  // for 768 x 768 x 64; its first-ever JIT takes ~10-25 s (LLVM, 2048 live
  // floats per invocation), cached afterwards by Mesa's on-disk shader cache.
  // 8 x 4 JITs in ~4 s and runs ~10-25% slower.
  // 0 and 0: the tuning table's entry for the shape class (knobs tq, kb), else 16 x 4.
  int queries_per_invocation = 0;
  int key_block = 0;
};

// The two layouts the model uses, scale head_dim^-0.5 (croco), tiling from the tuning table:
// - self-attention on the fused qkv GEMM output [B*tokens, 3C], C = heads * head_dim:
//   q, k and v at columns 0, C and 2C of rows 3C wide (the same tensor three times);
AttentionParams self_attention_params(int64_t batch, int64_t tokens, int64_t heads, int64_t head_dim);
// - cross-attention on separate projections q [B*nq, C], k and v [B*nk, C].
AttentionParams cross_attention_params(int64_t batch, int64_t nq, int64_t nk, int64_t heads, int64_t head_dim);

// Kernel tuning (runtime/tuning.h).

std::string attention_shape_class(const AttentionParams& params);
// The tilings tried (the default 16 x 4 first).
std::vector<KernelConfig> attention_candidates(const DeviceInfo& info);
AttentionParams with_attention_config(AttentionParams params, const KernelConfig& config);

// out: [B*nq, num_heads*head_dim] (any shape with that element count), heads
// concatenated in order, ready for the output projection. Requires head_dim,
// strides and offsets to be multiples of 4 and q/k/v bound at 16-byte offsets.
void record_attention(CommandStream& cs, const DeviceTensor& q, const DeviceTensor& k,
                      const DeviceTensor& v, const DeviceTensor& out, const AttentionParams& params);

// Multiply-adds counted as 2 FLOPs: Q K^T and P V.
inline double attention_flops(const AttentionParams& a) {
  return 4.0 * double(a.batch) * double(a.num_heads) * double(a.nq) * double(a.nk) * double(a.head_dim);
}

}  // namespace r3::ops
