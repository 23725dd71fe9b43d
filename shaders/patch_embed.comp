#version 450
#extension GL_EXT_samplerless_texture_functions : require
// Patch embedding: Conv2d(Cin, C, kernel P, stride P) with bias, written as
// tokens: out[b, ty*w + tx, n] = bias[n] + sum_{c,ky,kx} w[n,c,ky,kx] *
// img[b, c, ty*P+ky, tx*P+kx]. A GEMM [B*N, K=Cin*P*P] x [C, K]^T whose input
// rows are gathered straight from the image (patch rows are contiguous). Each
// invocation computes TM tokens x TN channels; adjacent invocations take
// adjacent token tiles of one channel block so they share weight addresses.
// VEC4=1 reads image and weights as RGBA32F texels (P % 4 == 0), else R32F.
#extension GL_EXT_control_flow_attributes : enable

layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;
layout(constant_id = 1) const int TM = 8;
layout(constant_id = 2) const int TN = 8;
layout(constant_id = 3) const int P = 16;
layout(constant_id = 4) const int VEC4 = 1;

const int PT = VEC4 == 1 ? P / 4 : P;  // texels per patch row

layout(binding = 0) uniform textureBuffer X;     // [B, Cin, H, W]
layout(binding = 1) uniform textureBuffer Wt;    // [C, Cin*P*P]
layout(binding = 2) uniform textureBuffer Bias;  // [C] R32F
layout(binding = 3) writeonly buffer Y { float y[]; };  // [B, N, C]

layout(push_constant) uniform Params {
  int B, Cin, H, W;
  int C, h, w;
  int m_tiles, tiles;
} p;

void main() {
  int t = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (t >= p.tiles) return;
  int mt = t % p.m_tiles;
  int nt = t / p.m_tiles;
  int N = p.h * p.w;
  int M = p.B * N;
  int m0 = mt * TM, n0 = nt * TN;
  int WT = p.W / (VEC4 == 1 ? 4 : 1);  // texels per image row
  int KT = p.Cin * P * PT;               // texels per weight row

  int xbase[TM];
  [[unroll]] for (int i = 0; i < TM; ++i) {
    int m = min(m0 + i, M - 1);
    int b = m / N, q = m % N;
    int ty = q / p.w, tx = q % p.w;
    xbase[i] = (b * p.Cin * p.H + ty * P) * WT + tx * PT;
  }
  int wbase[TN];
  [[unroll]] for (int j = 0; j < TN; ++j) wbase[j] = min(n0 + j, p.C - 1) * KT;

  float acc[TM][TN];
  [[unroll]] for (int i = 0; i < TM; ++i)
    [[unroll]] for (int j = 0; j < TN; ++j) acc[i][j] = 0.0;

  int kw = 0;  // running weight texel index within a row
  for (int c = 0; c < p.Cin; ++c) {
    for (int ky = 0; ky < P; ++ky) {
      int xo = (c * p.H + ky) * WT;
      [[unroll]] for (int kx = 0; kx < PT; ++kx) {
        if (VEC4 == 1) {
          vec4 xv[TM];
          [[unroll]] for (int i = 0; i < TM; ++i) xv[i] = texelFetch(X, xbase[i] + xo + kx);
          [[unroll]] for (int j = 0; j < TN; ++j) {
            vec4 wv = texelFetch(Wt, wbase[j] + kw + kx);
            [[unroll]] for (int i = 0; i < TM; ++i) acc[i][j] += dot(xv[i], wv);
          }
        } else {
          float xv[TM];
          [[unroll]] for (int i = 0; i < TM; ++i) xv[i] = texelFetch(X, xbase[i] + xo + kx).x;
          [[unroll]] for (int j = 0; j < TN; ++j) {
            float wv = texelFetch(Wt, wbase[j] + kw + kx).x;
            [[unroll]] for (int i = 0; i < TM; ++i) acc[i][j] += xv[i] * wv;
          }
        }
      }
      kw += PT;
    }
  }

  [[unroll]] for (int j = 0; j < TN; ++j) {
    int n = n0 + j;
    if (n >= p.C) break;
    float bv = texelFetch(Bias, n).x;
    [[unroll]] for (int i = 0; i < TM; ++i) {
      int m = m0 + i;
      if (m >= M) break;
      y[m * p.C + n] = acc[i][j] + bv;
    }
  }
}
