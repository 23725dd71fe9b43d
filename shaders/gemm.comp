#version 450
#extension GL_EXT_samplerless_texture_functions : require
// Y[M,N] = X[M,K] W[N,K]^T (+ bias[N]) (then GELU) (+ R[M,N]); PyTorch Linear
// layout for W, row-major activations. Each invocation computes a TM x TN
// register tile; loads go through uniform texel buffers (the fast load path on
// lavapipe). VEC4=1 reads X and W as RGBA32F texels (K % 4 == 0), else R32F.
#extension GL_EXT_control_flow_attributes : enable
#include "common.glsl"

layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;
layout(constant_id = 1) const int TM = 4;
layout(constant_id = 2) const int TN = 4;
layout(constant_id = 3) const int VEC4 = 1;
layout(constant_id = 4) const int HAS_BIAS = 1;
layout(constant_id = 5) const int ACT = 0;       // 0 none, 1 exact GELU
layout(constant_id = 6) const int HAS_RESIDUAL = 0;

layout(binding = 0) uniform textureBuffer X;     // [M, K]
layout(binding = 1) uniform textureBuffer W;     // [N, K]
layout(binding = 2) uniform textureBuffer B;     // [N] R32F
layout(binding = 3) uniform textureBuffer R;     // [M, N] R32F residual
layout(binding = 4) writeonly buffer Y { float y[]; };

layout(push_constant) uniform Params {
  int M, N, K;
  int tiles_n;   // ceil(N / TN)
} p;

void main() {
  int tile = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  int tiles_m = (p.M + TM - 1) / TM;
  if (tile >= tiles_m * p.tiles_n) return;
  int m0 = (tile / p.tiles_n) * TM;
  int n0 = (tile % p.tiles_n) * TN;

  // Rows past the edge are clamped (read valid memory), their results dropped.
  int xrow[TM];
  int wrow[TN];
  [[unroll]] for (int i = 0; i < TM; ++i) xrow[i] = min(m0 + i, p.M - 1);
  [[unroll]] for (int j = 0; j < TN; ++j) wrow[j] = min(n0 + j, p.N - 1);

  float acc[TM][TN];
  [[unroll]] for (int i = 0; i < TM; ++i)
    [[unroll]] for (int j = 0; j < TN; ++j) acc[i][j] = 0.0;

  if (VEC4 == 1) {
    int K4 = p.K >> 2;
    for (int k = 0; k < K4; ++k) {
      vec4 xv[TM];
      [[unroll]] for (int i = 0; i < TM; ++i) xv[i] = texelFetch(X, xrow[i] * K4 + k);
      [[unroll]] for (int j = 0; j < TN; ++j) {
        vec4 wv = texelFetch(W, wrow[j] * K4 + k);
        [[unroll]] for (int i = 0; i < TM; ++i) acc[i][j] += dot(xv[i], wv);
      }
    }
  } else {
    for (int k = 0; k < p.K; ++k) {
      float xv[TM];
      [[unroll]] for (int i = 0; i < TM; ++i) xv[i] = texelFetch(X, xrow[i] * p.K + k).x;
      [[unroll]] for (int j = 0; j < TN; ++j) {
        float wv = texelFetch(W, wrow[j] * p.K + k).x;
        [[unroll]] for (int i = 0; i < TM; ++i) acc[i][j] += xv[i] * wv;
      }
    }
  }

  [[unroll]] for (int j = 0; j < TN; ++j) {
    int n = n0 + j;
    if (n >= p.N) break;
    float b = HAS_BIAS == 1 ? texelFetch(B, n).x : 0.0;
    [[unroll]] for (int i = 0; i < TM; ++i) {
      int m = m0 + i;
      if (m >= p.M) break;
      float v = acc[i][j] + b;
      if (ACT == 1) v = r3_gelu(v);
      if (HAS_RESIDUAL == 1) v += texelFetch(R, m * p.N + n).x;
      y[m * p.N + n] = v;
    }
  }
}
