#version 450
#extension GL_EXT_samplerless_texture_functions : require
// Y[M,N] = X[M,K] W^T (+ bias[N]) (then GELU) (+ R[M,N]): the GPU variant.
// One workgroup computes a BM x BN block of Y. Per step of BK along K the group
// stages the BM x BK block of X and the BK x BN block of W in shared memory
// (coalesced texel loads: adjacent invocations read adjacent texels), then
// every invocation accumulates its TM x TN sub-tile from shared memory. The
// sub-tile is strided (rows ty + i*BM/TM, columns tx + j*BN/TN) so that adjacent
// invocations read adjacent shared words and store adjacent outputs.
//
// Same bindings, push constants and W layouts as gemm_tiled.comp, so the
// model's packed weights (float32 or float16 texels) serve both kernels:
// - W_PACKED=1: packed [K4][NP][4] read as RGBA texels k4*NP + r3_linear_pack_slot(n).
// - W_PACKED=0: PyTorch layout [N, K] float32 read as R32F texels n*K + k.
// X: VEC_X=1 reads RGBA texels (K % 4 == 0, 16-byte aligned), else R32F.
// Lavapipe runs this correctly but slowly (barriers and shared memory are
// emulated); CPU devices use gemm_tiled.comp.
#extension GL_EXT_control_flow_attributes : enable
#include "common.glsl"

layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;  // (BM/TM) * (BN/TN)
layout(constant_id = 1) const int BM = 64;
layout(constant_id = 2) const int BN = 64;
layout(constant_id = 3) const int BK = 16;  // multiple of 4
layout(constant_id = 4) const int TM = 4;
layout(constant_id = 5) const int TN = 4;
layout(constant_id = 6) const int VEC_X = 1;
layout(constant_id = 7) const int W_PACKED = 1;
layout(constant_id = 8) const int ACT = 0;  // 1: exact GELU after the bias

layout(binding = 0) uniform textureBuffer X;     // [M, K]
layout(binding = 1) uniform textureBuffer W;     // see above
layout(binding = 2) uniform textureBuffer B;     // [N] R32F
layout(binding = 3) uniform textureBuffer R;     // [M, N] R32F residual
layout(binding = 4) writeonly buffer Y { float y[]; };

layout(push_constant) uniform Params {
  int M, N, K;
  int wn;  // W texel columns: NP (packed) or N (PyTorch layout)
  int has_bias, has_residual;
} p;

const int BK4 = BK / 4;
const int XS = BM + 1;  // padded row of xs: the k-major stores of one X texel hit different banks
const int NT = (BM / TM) * (BN / TN);
shared float xs[BK * XS];  // xs[k * XS + m]
shared float ws[BK * BN];  // ws[k * BN + n]

void main() {
  const int lid = int(gl_LocalInvocationID.x);
  const int m0 = int(gl_WorkGroupID.y) * BM, n0 = int(gl_WorkGroupID.x) * BN;
  const int tx = lid % (BN / TN), ty = lid / (BN / TN);
  const int K4 = (p.K + 3) >> 2;

  float acc[TM][TN];
  [[unroll]] for (int i = 0; i < TM; ++i)
    [[unroll]] for (int j = 0; j < TN; ++j) acc[i][j] = 0.0;

  for (int kb = 0; kb < K4; kb += BK4) {
    // X block: BM rows x BK4 texels; adjacent invocations take adjacent texels of a row.
    for (int t = lid; t < BM * BK4; t += NT) {
      const int r = t / BK4, q = t - (t / BK4) * BK4;
      const int m = min(m0 + r, p.M - 1), k4 = kb + q;  // rows past M: valid memory, results dropped
      vec4 v = vec4(0.0);
      if (k4 < K4) {
        if (VEC_X == 1) {
          v = texelFetch(X, m * K4 + k4);
        } else {
          const int k = 4 * k4;
          ivec4 kk = min(ivec4(k, k + 1, k + 2, k + 3), ivec4(p.K - 1));
          v = vec4(texelFetch(X, m * p.K + kk.x).x, texelFetch(X, m * p.K + kk.y).x,
                   texelFetch(X, m * p.K + kk.z).x, texelFetch(X, m * p.K + kk.w).x);
          v = mix(vec4(0.0), v, lessThan(ivec4(k, k + 1, k + 2, k + 3), ivec4(p.K)));
        }
      }
      [[unroll]] for (int c = 0; c < 4; ++c) xs[(4 * q + c) * XS + r] = v[c];
    }
    // W block: BN columns x BK4 texels; adjacent invocations take adjacent columns.
    for (int t = lid; t < BN * BK4; t += NT) {
      const int q = t / BN, c0 = t - (t / BN) * BN;
      const int k4 = kb + q;
      vec4 v = vec4(0.0);
      if (k4 < K4) {
        if (W_PACKED == 1) {
          v = texelFetch(W, k4 * p.wn + r3_linear_pack_slot(min(n0 + c0, p.wn - 1)));
        } else {
          const int n = min(n0 + c0, p.N - 1), k = 4 * k4;
          ivec4 kk = min(ivec4(k, k + 1, k + 2, k + 3), ivec4(p.K - 1));
          v = vec4(texelFetch(W, n * p.K + kk.x).x, texelFetch(W, n * p.K + kk.y).x,
                   texelFetch(W, n * p.K + kk.z).x, texelFetch(W, n * p.K + kk.w).x);
          v = mix(vec4(0.0), v, lessThan(ivec4(k, k + 1, k + 2, k + 3), ivec4(p.K)));
        }
      }
      [[unroll]] for (int c = 0; c < 4; ++c) ws[(4 * q + c) * BN + c0] = v[c];
    }
    barrier();
    [[unroll]] for (int k = 0; k < BK; ++k) {
      float a[TM], b[TN];
      [[unroll]] for (int i = 0; i < TM; ++i) a[i] = xs[k * XS + ty + i * (BM / TM)];
      [[unroll]] for (int j = 0; j < TN; ++j) b[j] = ws[k * BN + tx + j * (BN / TN)];
      [[unroll]] for (int i = 0; i < TM; ++i)
        [[unroll]] for (int j = 0; j < TN; ++j) acc[i][j] = fma(a[i], b[j], acc[i][j]);
    }
    barrier();
  }

  [[unroll]] for (int i = 0; i < TM; ++i) {
    const int m = m0 + ty + i * (BM / TM);
    [[unroll]] for (int j = 0; j < TN; ++j) {
      const int n = n0 + tx + j * (BN / TN);
      if (m < p.M && n < p.N) {
        float v = acc[i][j];
        if (p.has_bias != 0) v += texelFetch(B, n).x;
        if (ACT == 1) v = r3_gelu(v);
        if (p.has_residual != 0) v += texelFetch(R, m * p.N + n).x;
        y[m * p.N + n] = v;
      }
    }
  }
}
