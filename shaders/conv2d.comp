#version 450
// 2D convolution over NCHW as an implicit GEMM: y[b,o,oy,ox] = bias[o] +
// sum_{c,ky,kx} w[o,c,ky,kx] * x[b,c,oy*S-pad+ky, ox*S-pad+kx] (zero padding),
// optionally ReLU on the input as it is loaded (pre-activation units) and a
// residual added at the end. Each invocation computes a TCO x TP register tile:
// TCO output channels by TP consecutive pixels of one output row. Per (c, ky) it
// loads the input row segment the TP pixels need once ((TP-1)*S + KW values) and
// reuses it across kx. Loads go through R32F texel buffers (the fast path on
// lavapipe); W is read as rows [Cout, Cin*KH*KW].
#extension GL_EXT_control_flow_attributes : enable

layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;
layout(constant_id = 1) const int TCO = 8;     // output channels per invocation
layout(constant_id = 2) const int TP = 8;      // output pixels (along a row) per invocation
layout(constant_id = 3) const int KH = 3;
layout(constant_id = 4) const int KW = 3;
layout(constant_id = 5) const int S = 1;       // stride (both axes)

const int SEG = (TP - 1) * S + KW;             // input values one row of the tile touches

layout(binding = 0) uniform samplerBuffer X;   // [B, Cin, H, W]
layout(binding = 1) uniform samplerBuffer Wt;  // [Cout, Cin*KH*KW]
layout(binding = 2) uniform samplerBuffer Bias;  // [Cout]
layout(binding = 3) uniform samplerBuffer R;   // [B, Cout, Ho, Wo] residual
layout(binding = 4) writeonly buffer Y { float y[]; };

layout(push_constant) uniform Params {
  int B, Cin, H, W;
  int Cout, Ho, Wo, pad;
  int tiles_x, co_blocks, tiles;
  float relu_floor;   // 0 applies ReLU to x on load, -inf leaves x as is
  int has_bias, has_residual;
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

  const int K = p.Cin * KH * KW;
  int wrow[TCO];
  [[unroll]] for (int i = 0; i < TCO; ++i) wrow[i] = min(co0 + i, p.Cout - 1) * K;

  // Columns of the row segment: clamped addresses plus validity (zero padding).
  int ix0 = ox0 * S - p.pad;
  int col[SEG];
  bool colok[SEG];
  [[unroll]] for (int j = 0; j < SEG; ++j) {
    int ix = ix0 + j;
    colok[j] = ix >= 0 && ix < p.W;
    col[j] = clamp(ix, 0, p.W - 1);
  }
  int iy0 = oy * S - p.pad;

  float acc[TCO][TP];
  [[unroll]] for (int i = 0; i < TCO; ++i)
    [[unroll]] for (int j = 0; j < TP; ++j) acc[i][j] = 0.0;

  int plane = p.H * p.W;
  int xbase = b * p.Cin * plane;
  for (int c = 0; c < p.Cin; ++c) {
    int cbase = xbase + c * plane;
    int wc = c * KH * KW;
    [[unroll]] for (int ky = 0; ky < KH; ++ky) {
      int iy = iy0 + ky;
      bool rowok = iy >= 0 && iy < p.H;
      int rbase = cbase + clamp(iy, 0, p.H - 1) * p.W;
      float seg[SEG];
      [[unroll]] for (int j = 0; j < SEG; ++j) {
        float v = texelFetch(X, rbase + col[j]).x;
        seg[j] = (rowok && colok[j]) ? max(v, p.relu_floor) : 0.0;
      }
      [[unroll]] for (int kx = 0; kx < KW; ++kx) {
        int wk = wc + ky * KW + kx;
        [[unroll]] for (int i = 0; i < TCO; ++i) {
          float wv = texelFetch(Wt, wrow[i] + wk).x;
          [[unroll]] for (int j = 0; j < TP; ++j) acc[i][j] += wv * seg[j * S + kx];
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
      y[obase + ox] = v;
    }
  }
}
