#version 450
// 2D convolution over NCHW as an implicit GEMM: y[b,o,oy,ox] = bias[o] +
// sum_{c,ky,kx} w[o,c,ky,kx] * x[b,c,oy*S-PAD+ky, ox*S-PAD+kx] (zero padding),
// optionally ReLU on the input as it is loaded (pre-activation units) and up to
// two residuals added at the end ((conv + bias + R) + R2: the DPT fusion block's
// a + RCU1(b) = a + (b + conv2(...)) in one dispatch).
//
// Each invocation computes a TCO x TP register tile: TCO output channels by TP
// consecutive pixels of one output row. Per (c, ky) it loads the input row
// segment those pixels need once ((TP-1)*S + KW values) and reuses it across kx.
// Everything goes through texel buffers (the fast load path on lavapipe):
// - weights are pre-packed as [Cin*KH*KW][CoutP] (CoutP = Cout rounded up to 16,
//   zero filled), so the TCO channels of one tap are TCO/4 RGBA texels;
// - VEC_X=1 (W % 4 == 0) reads the row segment as aligned RGBA texels (the tile
//   start ox0*S is a multiple of 4, so the misalignment (-PAD) mod 4 is a
//   constant), VEC_X=0 reads R32F texels.
#extension GL_EXT_control_flow_attributes : enable

layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;
layout(constant_id = 1) const int TCO = 16;    // output channels per invocation (multiple of 4)
layout(constant_id = 2) const int TP = 16;     // output pixels (along a row) per invocation (multiple of 4)
layout(constant_id = 3) const int KH = 3;
layout(constant_id = 4) const int KW = 3;
layout(constant_id = 5) const int S = 1;       // stride (both axes)
layout(constant_id = 6) const int PAD = 1;     // zero padding (both axes)
layout(constant_id = 7) const int VEC_X = 1;

const int SEG = (TP - 1) * S + KW;             // input values one row of the tile touches
const int OFF = (4 - PAD % 4) % 4;             // segment start within its first aligned texel
const int NV = (OFF + SEG + 3) / 4;            // aligned texels covering the segment
const int TQ = TCO / 4;

layout(binding = 0) uniform samplerBuffer X;   // [B, Cin, H, W]: RGBA32F if VEC_X, else R32F
layout(binding = 1) uniform samplerBuffer Wp;  // [Cin*KH*KW, CoutP] RGBA32F
layout(binding = 2) uniform samplerBuffer Bias;  // [Cout] R32F
layout(binding = 3) uniform samplerBuffer R;   // [B, Cout, Ho, Wo] R32F residual
layout(binding = 4) writeonly buffer Y { float y[]; };
layout(binding = 5) uniform samplerBuffer R2;  // [B, Cout, Ho, Wo] R32F second residual

layout(push_constant) uniform Params {
  int B, Cin, H, W;
  int Cout, Ho, Wo, coutp4;   // coutp4 = CoutP / 4
  int tiles_x, co_blocks, tiles;
  float relu_floor;           // 0 applies ReLU to x on load, -inf leaves x as is
  int has_bias, has_residual, has_residual2;
} p;

void main() {
  int t = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (t >= p.tiles) return;
  // Adjacent invocations take adjacent pixel tiles of the same channel block,
  // so their weight loads hit the same addresses.
  int xt = t % p.tiles_x;
  t /= p.tiles_x;
  int oy = t % p.Ho;
  t /= p.Ho;
  int cob = t % p.co_blocks;
  int b = t / p.co_blocks;
  int ox0 = xt * TP;
  int co0 = cob * TCO;

  // Columns of the row segment: validity (zero padding) and, for R32F loads,
  // clamped addresses.
  int ix0 = ox0 * S - PAD;
  int col[SEG];
  bool colok[SEG];
  [[unroll]] for (int j = 0; j < SEG; ++j) {
    int ix = ix0 + j;
    colok[j] = ix >= 0 && ix < p.W;
    col[j] = clamp(ix, 0, p.W - 1);
  }
  int iy0 = oy * S - PAD;
  int last_texel = (p.B * p.Cin * p.H * p.W) / 4 - 1;

  float acc[TCO][TP];
  [[unroll]] for (int i = 0; i < TCO; ++i)
    [[unroll]] for (int j = 0; j < TP; ++j) acc[i][j] = 0.0;

  int plane = p.H * p.W;
  int xbase = b * p.Cin * plane;
  int wq0 = cob * TQ;
  for (int c = 0; c < p.Cin; ++c) {
    int cbase = xbase + c * plane;
    [[dont_unroll]] for (int ky = 0; ky < KH; ++ky) {
      int iy = iy0 + ky;
      bool rowok = iy >= 0 && iy < p.H;
      int rbase = cbase + clamp(iy, 0, p.H - 1) * p.W;
      float seg[SEG];
      if (VEC_X == 1) {
        // Texel of segment element 0 starts OFF floats earlier (ix0 - OFF is a multiple of 4).
        int t0 = (rbase + ix0 - OFF) >> 2;
        float raw[4 * NV];
        [[unroll]] for (int v = 0; v < NV; ++v) {
          vec4 q = texelFetch(X, clamp(t0 + v, 0, last_texel));
          raw[4 * v] = q.x, raw[4 * v + 1] = q.y, raw[4 * v + 2] = q.z, raw[4 * v + 3] = q.w;
        }
        [[unroll]] for (int j = 0; j < SEG; ++j)
          seg[j] = (rowok && colok[j]) ? max(raw[OFF + j], p.relu_floor) : 0.0;
      } else {
        [[unroll]] for (int j = 0; j < SEG; ++j) {
          float v = texelFetch(X, rbase + col[j]).x;
          seg[j] = (rowok && colok[j]) ? max(v, p.relu_floor) : 0.0;
        }
      }
      [[unroll]] for (int kx = 0; kx < KW; ++kx) {
        int wt = ((c * KH + ky) * KW + kx) * p.coutp4 + wq0;
        [[unroll]] for (int q = 0; q < TQ; ++q) {
          vec4 wv = texelFetch(Wp, wt + q);
          [[unroll]] for (int j = 0; j < TP; ++j) {
            float xv = seg[j * S + kx];
            acc[4 * q + 0][j] += wv.x * xv;
            acc[4 * q + 1][j] += wv.y * xv;
            acc[4 * q + 2][j] += wv.z * xv;
            acc[4 * q + 3][j] += wv.w * xv;
          }
        }
      }
    }
  }

  [[unroll]] for (int i = 0; i < TCO; ++i) {
    int co = co0 + i;
    if (co >= p.Cout) break;
    float bv = p.has_bias != 0 ? texelFetch(Bias, co).x : 0.0;
    int obase = ((b * p.Cout + co) * p.Ho + oy) * p.Wo;
    [[unroll]] for (int j = 0; j < TP; ++j) {
      int ox = ox0 + j;
      if (ox >= p.Wo) break;
      float v = acc[i][j] + bv;
      if (p.has_residual != 0) v += texelFetch(R, obase + ox).x;
      if (p.has_residual2 != 0) v += texelFetch(R2, obase + ox).x;
      y[obase + ox] = v;
    }
  }
}
