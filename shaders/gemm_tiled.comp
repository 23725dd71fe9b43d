#version 450
#extension GL_EXT_samplerless_texture_functions : require
// Y[M,N] = X[M,K] W^T (+ bias[N]) (then GELU) (+ R[M,N]), large register tiles.
// Each invocation computes TM rows x TN columns; per step of 4 along K it loads
// TM RGBA texels of X and TN RGBA texels of W (TM + TN fetches for 4*TM*TN
// multiply-adds). All loads go through texel buffers (the fast path on lavapipe).
//
// W layouts (W_PACKED):
// - 1: packed [K4][NP][4], K4 = ceil(K/4), NP = N rounded up to 32, zero filled:
//   texel k4*NP + r3_linear_pack_slot(n) holds W[n, 4k4 .. 4k4+3] (the slots
//   permute each block of 32 columns so that column order 2 reads 8 adjacent
//   texels per subgroup fetch).
// - 0: PyTorch layout [N, K] read as RGBA texels n*K4 + k4 (needs K % 4 == 0).
// X: VEC_X=1 reads RGBA texels (K % 4 == 0, 16-byte aligned), VEC_X=0 reads
// R32F texels with the K tail zeroed (only with the packed W, whose K tail is 0).
#extension GL_EXT_control_flow_attributes : enable
#include "common.glsl"

layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;
layout(constant_id = 1) const int TM = 16;
layout(constant_id = 2) const int TN = 16;
layout(constant_id = 3) const int VEC_X = 1;
layout(constant_id = 4) const int W_PACKED = 1;
// Column order. 1: the 8 invocations of a subgroup share one block of 8*TN
// columns, lane l taking columns l, l+8, ... (one W fetch of the subgroup
// covers 8 adjacent texels); 2: the same block in groups of 4 adjacent columns,
// lane l taking 4l..4l+3, 4l+32..4l+35, ... (TN % 4 == 0), so every lane can
// write its outputs as RGBA texels; 0: each invocation takes TN adjacent columns.
layout(constant_id = 5) const int INTERLEAVE = 1;
// Exact GELU after the bias: specialized (TM*TN inlined copies of the erf would
// cost every variant JIT time), bias and residual are push-constant flags.
layout(constant_id = 6) const int ACT = 0;
// 1 (columns in groups of 4: INTERLEAVE 0 or 2 with TN % 4 == 0; N % 4 == 0 and
// 16-byte aligned y, bias and residual): the epilogue reads bias and residual
// as RGBA texels and stores vec4s. Stores take lavapipe's slow per-lane path:
// one vec4 store instead of four scalar ones (and the unrolled epilogue below)
// cut the epilogue of a 768x3072 output from ~7.5 to ~2 ms.
layout(constant_id = 7) const int VEC_Y = 0;
// 1: the GELU epilogue unrolled as well (TM*TN inlined GELUs). Mesa 25's
// lavapipe keeps the accumulators in registers only when every index is a
// constant: the looped epilogue below halves its GEMM speed (29 against 59
// GFLOP/s at 196x1024x4096). Mesa 22.3 runs the looped one ~15% faster and
// compiles the unrolled one for seconds.
layout(constant_id = 8) const int UNROLL_ACT = 0;

layout(binding = 0) uniform textureBuffer X;     // [M, K]
layout(binding = 1) uniform textureBuffer W;     // see above, RGBA
layout(binding = 2) uniform textureBuffer B;     // [N] R32F (RGBA if VEC_Y)
layout(binding = 3) uniform textureBuffer R;     // [M, N] R32F residual (RGBA if VEC_Y)
layout(binding = 4) writeonly buffer Y { float y[]; };
layout(binding = 4) writeonly buffer Y4 { vec4 y4[]; };  // the same buffer as RGBA (VEC_Y)

layout(push_constant) uniform Params {
  int M, N, K;
  int tiles_n;   // ceil(N / TN)
  int tiles;     // tiles_n * ceil(M / TM)
  int wn;        // W texel columns: NP (packed) or N (PyTorch layout)
  // Epilogue flags (push constants, not specialization: fewer JIT-compiled variants).
  int has_bias, has_residual;
} p;

int coloff(int j) {
  return INTERLEAVE == 1 ? 8 * j : INTERLEAVE == 2 ? 32 * (j >> 2) + (j & 3) : j;
}

void main() {
  int tile = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (tile >= p.tiles) return;
  // Column j of this invocation's tile is n0 + coloff(j).
  int m0, n0;
  if (INTERLEAVE != 0) {
    int g = tile >> 3;   // p.tiles_n counts blocks of 8*TN columns here
    m0 = (g / p.tiles_n) * TM;
    n0 = (g % p.tiles_n) * (8 * TN) + (INTERLEAVE == 2 ? 4 : 1) * (tile & 7);
  } else {
    m0 = (tile / p.tiles_n) * TM;
    n0 = (tile % p.tiles_n) * TN;
  }
  int K4 = (p.K + 3) >> 2;

  // Rows / columns past the edge are clamped (valid memory), their results dropped.
  int xbase[TM];
  int wbase[TN];
  [[unroll]] for (int i = 0; i < TM; ++i) xbase[i] = min(m0 + i, p.M - 1) * (VEC_X == 1 ? K4 : p.K);
  [[unroll]] for (int j = 0; j < TN; ++j) wbase[j] = W_PACKED == 1 ? r3_linear_pack_slot(min(n0 + coloff(j), p.wn - 1)) : min(n0 + coloff(j), p.N - 1) * K4;
  int wstep = W_PACKED == 1 ? p.wn : 1;

  float acc[TM][TN];
  [[unroll]] for (int i = 0; i < TM; ++i)
    [[unroll]] for (int j = 0; j < TN; ++j) acc[i][j] = 0.0;

  int woff = 0;
  for (int k4 = 0; k4 < K4; ++k4, woff += wstep) {
    vec4 xv[TM];
    if (VEC_X == 1) {
      [[unroll]] for (int i = 0; i < TM; ++i) xv[i] = texelFetch(X, xbase[i] + k4);
    } else {
      int k = 4 * k4;
      bvec4 ok = lessThan(ivec4(k, k + 1, k + 2, k + 3), ivec4(p.K));
      ivec4 kk = min(ivec4(k, k + 1, k + 2, k + 3), ivec4(p.K - 1));
      [[unroll]] for (int i = 0; i < TM; ++i) {
        vec4 v = vec4(texelFetch(X, xbase[i] + kk.x).x, texelFetch(X, xbase[i] + kk.y).x,
                      texelFetch(X, xbase[i] + kk.z).x, texelFetch(X, xbase[i] + kk.w).x);
        xv[i] = mix(vec4(0.0), v, ok);
      }
    }
    [[unroll]] for (int j = 0; j < TN; ++j) {
      vec4 wv = texelFetch(W, wbase[j] + woff);
      [[unroll]] for (int i = 0; i < TM; ++i) acc[i][j] += dot(xv[i], wv);
    }
  }

  // Epilogue over a flat copy of the tile in a loop that is not unrolled: one
  // inlined bias/GELU/residual/store instead of TM*TN (the erf is long; fully
  // unrolled, a 24x16 GELU variant took ~10 s to JIT on lavapipe). The copy
  // uses constant indices only, so the accumulators stay in registers above.
  if (VEC_Y == 1 && (ACT == 0 || UNROLL_ACT == 1)) {
    // Unrolled: constant indices keep the accumulators where they are (a loop
    // over a copy reads it through lavapipe's slow indirect addressing).
    [[unroll]] for (int i = 0; i < TM; ++i) {
      int m = m0 + i;
      if (m >= p.M) break;
      [[unroll]] for (int j = 0; j < TN; j += 4) {
        int n = n0 + coloff(j);
        if (n >= p.N) continue;
        vec4 v = vec4(acc[i][j], acc[i][j + 1], acc[i][j + 2], acc[i][j + 3]);
        if (p.has_bias != 0) v += texelFetch(B, n >> 2);
        if (ACT == 1) v = vec4(r3_gelu(v.x), r3_gelu(v.y), r3_gelu(v.z), r3_gelu(v.w));
        int o = (m * p.N + n) >> 2;
        if (p.has_residual != 0) v += texelFetch(R, o);
        y4[o] = v;
      }
    }
    return;
  }
  float outv[TM * TN];
  [[unroll]] for (int i = 0; i < TM; ++i)
    [[unroll]] for (int j = 0; j < TN; ++j) outv[i * TN + j] = acc[i][j];
  if (VEC_Y == 1) {
    // Groups of 4 adjacent columns: all inside N or all outside (N % 4 == 0).
    [[dont_unroll]] for (int e = 0; e < TM * TN; e += 4) {
      int i = e / TN, j = e - (e / TN) * TN;
      int m = m0 + i, n = n0 + coloff(j);
      if (m >= p.M || n >= p.N) continue;
      vec4 v = vec4(outv[e], outv[e + 1], outv[e + 2], outv[e + 3]);
      if (p.has_bias != 0) v += texelFetch(B, n >> 2);
      if (ACT == 1) v = vec4(r3_gelu(v.x), r3_gelu(v.y), r3_gelu(v.z), r3_gelu(v.w));
      int o = (m * p.N + n) >> 2;
      if (p.has_residual != 0) v += texelFetch(R, o);
      y4[o] = v;
    }
    return;
  }
  [[dont_unroll]] for (int e = 0; e < TM * TN; ++e) {
    int i = e / TN, j = e - (e / TN) * TN;
    int m = m0 + i, n = n0 + coloff(j);
    if (m >= p.M || n >= p.N) continue;
    float v = outv[e];
    if (p.has_bias != 0) v += texelFetch(B, n).x;
    if (ACT == 1) v = r3_gelu(v);
    if (p.has_residual != 0) v += texelFetch(R, m * p.N + n).x;
    y[m * p.N + n] = v;
  }
}
