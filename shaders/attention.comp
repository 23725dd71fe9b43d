#version 450
#extension GL_EXT_samplerless_texture_functions : require
// Fused multi-head attention out = softmax(Q K^T * scale) V, flash style: one
// pass over the keys in blocks of KB with an online softmax in fp32 (running
// max m, running sum l, output rescaled by exp(m_old - m_new)). Each invocation
// owns TQ queries of one (batch, head) and keeps their q rows and output
// accumulators in registers; q/k/v are read as RGBA32F texels straight from the
// GEMM outputs (row stride and column offset in texels), so the fused qkv
// buffer serves self-attention without copies. Scores are dot(q, k) * scale
// (scale after the product, as croco), kept in base-2 units for exp2.
#extension GL_EXT_control_flow_attributes : enable

layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;
layout(constant_id = 1) const int TQ = 16;  // queries per invocation
layout(constant_id = 2) const int KB = 4;   // keys per block
layout(constant_id = 3) const int D = 64;   // head dim (multiple of 4)
const int D4 = D / 4;

layout(binding = 0) uniform textureBuffer Qt;
layout(binding = 1) uniform textureBuffer Kt;
layout(binding = 2) uniform textureBuffer Vt;
layout(binding = 3) writeonly buffer Out { vec4 o_out[]; };  // [B*nq, H*D] as texels

layout(push_constant) uniform Params {
  int B, H, nq, nk;
  int q_stride, q_offset;  // texels
  int k_stride, k_offset;
  int v_stride, v_offset;
  int groups;              // ceil(nq / TQ)
  float scale_log2;        // scale * log2(e)
} p;

void main() {
  int inv = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (inv >= p.B * p.H * p.groups) return;
  // Neighbouring invocations take neighbouring query groups of one head, so
  // they read the same keys at the same time.
  int g = inv % p.groups;
  int bh = inv / p.groups;
  int h = bh % p.H;
  int b = bh / p.H;
  int i0 = g * TQ;

  vec4 q[TQ][D4];
  vec4 acc[TQ][D4];
  float m[TQ];
  float l[TQ];
  [[unroll]] for (int i = 0; i < TQ; ++i) {
    int r = b * p.nq + min(i0 + i, p.nq - 1);  // past the edge: repeat the last query, result dropped
    int base = r * p.q_stride + p.q_offset + h * D4;
    [[unroll]] for (int d = 0; d < D4; ++d) {
      q[i][d] = texelFetch(Qt, base + d);
      acc[i][d] = vec4(0.0);
    }
    m[i] = -3.0e38;  // finite: exp2(m_old - m_new) is 0 for the first block without inf arithmetic
    l[i] = 0.0;
  }

  int krow0 = b * p.nk;
  int kcol = p.k_offset + h * D4;
  int vcol = p.v_offset + h * D4;
  for (int j0 = 0; j0 < p.nk; j0 += KB) {
    int kvalid = min(KB, p.nk - j0);
    int kt[KB];
    int vt[KB];
    float keep[KB];  // 1 for keys inside [0, nk), 0 for the tail's repeats
    [[unroll]] for (int j = 0; j < KB; ++j) {
      keep[j] = j < kvalid ? 1.0 : 0.0;
      int r = krow0 + j0 + min(j, kvalid - 1);  // tail: repeat the last key, masked below
      kt[j] = r * p.k_stride + kcol;
      vt[j] = r * p.v_stride + vcol;
    }
    float s[TQ][KB];
    [[unroll]] for (int i = 0; i < TQ; ++i)
      [[unroll]] for (int j = 0; j < KB; ++j) s[i][j] = 0.0;
    [[unroll]] for (int d = 0; d < D4; ++d) {
      vec4 kv[KB];
      [[unroll]] for (int j = 0; j < KB; ++j) kv[j] = texelFetch(Kt, kt[j] + d);
      [[unroll]] for (int i = 0; i < TQ; ++i)
        [[unroll]] for (int j = 0; j < KB; ++j) s[i][j] += dot(q[i][d], kv[j]);
    }
    float corr[TQ];
    [[unroll]] for (int i = 0; i < TQ; ++i) {
      // Branch-free masking (control flow here would split the huge unrolled
      // block and make the JIT far slower).
      float mx = m[i];
      [[unroll]] for (int j = 0; j < KB; ++j) {
        s[i][j] *= p.scale_log2;
        mx = max(mx, mix(-3.0e38, s[i][j], keep[j]));
      }
      corr[i] = exp2(m[i] - mx);
      m[i] = mx;
      float sum = 0.0;
      [[unroll]] for (int j = 0; j < KB; ++j) {
        float e = exp2(s[i][j] - mx) * keep[j];
        s[i][j] = e;
        sum += e;
      }
      l[i] = l[i] * corr[i] + sum;
    }
    [[unroll]] for (int d = 0; d < D4; ++d) {
      vec4 vv[KB];
      [[unroll]] for (int j = 0; j < KB; ++j) vv[j] = texelFetch(Vt, vt[j] + d);
      [[unroll]] for (int i = 0; i < TQ; ++i) {
        vec4 a = acc[i][d] * corr[i];
        [[unroll]] for (int j = 0; j < KB; ++j) a += s[i][j] * vv[j];
        acc[i][d] = a;
      }
    }
  }

  int HD4 = p.H * D4;
  [[unroll]] for (int i = 0; i < TQ; ++i) {
    if (i0 + i >= p.nq) break;
    float inv_l = 1.0 / l[i];
    int o = (b * p.nq + i0 + i) * HD4 + h * D4;
    [[unroll]] for (int d = 0; d < D4; ++d) o_out[o + d] = acc[i][d] * inv_l;
  }
}
