#version 450
#extension GL_EXT_samplerless_texture_functions : require
// 2D convolution over NCHW as an implicit GEMM: y[b,o,oy,ox] = bias[o] +
// sum_{c,ky,kx} w[o,c,ky,kx] * x[b,c,oy*S-PAD+ky, ox*S-PAD+kx] (zero padding),
// optionally ReLU on the input as it is loaded (pre-activation units) and up to
// two residuals added at the end ((conv + bias + R) + R2: the DPT fusion block's
// a + RCU1(b) = a + (b + conv2(...)) in one dispatch).
//
// Each invocation computes a TCO x TP register tile: TCO output channels by TP
// consecutive pixels of one output row. The reduction runs over blocks of 4
// input channels: per (channel block, ky) it loads the 4 input row segments the
// pixels need ((TP-1)*S + KW values each) once and reuses them across kx, and
// every accumulator takes one update of KW 4-wide dot products (KW*4
// multiply-adds per accumulator read and write: on lavapipe the accumulators
// live in memory, so per-multiply-add updates would cost as much as the math).
// One flat loop over (channel block, ky) (a nested loop measured ~1.5x slower:
// the accumulators go through another level of loop-carried copies). Zero
// padding masks the loaded values (none without padding: every input a kept
// output reads is inside the image); ReLU on load is a uniform branch.
// Everything goes through texel buffers (the fast load path on lavapipe):
// - weights are pre-packed as [ceil(Cin/4)*KH*KW][CoutP][4] (texel
//   (c4*KH*KW + tap)*CoutP + o holds w[o, 4c4..4c4+3, tap], zero past Cin and
//   Cout), so one tap of 4 channels for one output channel is one RGBA texel;
// - VEC_X=1 (W % 4 == 0) reads the row segments as aligned RGBA texels (the tile
//   start ox0*S is a multiple of 4, so the misalignment (-PAD) mod 4 is a
//   constant), VEC_X=0 reads R32F texels.
// Channels past Cin (the last block) read channel Cin-1 against zero weights.
#extension GL_EXT_control_flow_attributes : enable

layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;
layout(constant_id = 1) const int TCO = 16;    // output channels per invocation
layout(constant_id = 2) const int TP = 16;     // output pixels (along a row) per invocation (multiple of 4)
layout(constant_id = 3) const int KH = 3;
layout(constant_id = 4) const int KW = 3;
layout(constant_id = 5) const int S = 1;       // stride (both axes)
layout(constant_id = 6) const int PAD = 1;     // zero padding (both axes)
layout(constant_id = 7) const int VEC_X = 1;
// 1 (1x1, stride 1, no padding, VEC_X): the 8 invocations of a subgroup share a
// block of 8*TP pixels, lane l taking the texels (4 pixels) l, l+8, ... so one
// input fetch of the subgroup covers 8 adjacent texels (as gemm_tiled.comp).
layout(constant_id = 8) const int IL = 0;
// 1 (Wo % 4 == 0, 16-byte aligned y and residuals): the epilogue reads the
// residuals and writes y as RGBA texels of 4 pixels (a quarter of the stores,
// which go through the slow per-lane path otherwise).
layout(constant_id = 9) const int VEC_Y = 0;

const int SEG = (TP - 1) * S + KW;             // input values one row of the tile touches
const int OFF = (4 - PAD % 4) % 4;             // segment start within its first aligned texel
const int NV = (OFF + SEG + 3) / 4;            // aligned texels covering the segment

layout(binding = 0) uniform textureBuffer X;   // [B, Cin, H, W]: RGBA32F if VEC_X, else R32F
layout(binding = 1) uniform textureBuffer Wp;  // packed weight, RGBA32F or RGBA16F (f16 weights; read as float)
layout(binding = 2) uniform textureBuffer Bias;  // [Cout] R32F
layout(binding = 3) uniform textureBuffer R;   // [B, Cout, Ho, Wo] residual: R32F, RGBA32F if VEC_Y
layout(binding = 4) writeonly buffer Y { float y[]; };
layout(binding = 5) uniform textureBuffer R2;  // [B, Cout, Ho, Wo] second residual, as R
layout(binding = 6, rgba32f) uniform writeonly imageBuffer Yv;  // y as RGBA texels (VEC_Y)

layout(push_constant) uniform Params {
  int B, Cin, H, W;
  int Cout, Ho, Wo, coutp;    // coutp = CoutP (texels per tap row of the packed weight)
  int tiles_x, co_blocks, tiles;
  int relu;                   // 1: ReLU on the input as it is loaded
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
  int ox0 = IL == 1 ? (xt >> 3) * (8 * TP) + 4 * (xt & 7) : xt * TP;
  int co0 = cob * TCO;

  // Columns of the row segment: validity (zero padding) and, for R32F loads,
  // clamped addresses.
  int ix0 = ox0 * S - PAD;
  int col[SEG];
  bool colok[SEG];
  [[unroll]] for (int j = 0; j < SEG; ++j) {
    int ix = ix0 + (IL == 1 ? (j & 3) + 32 * (j >> 2) : j);
    colok[j] = ix >= 0 && ix < p.W;
    col[j] = clamp(ix, 0, p.W - 1);
  }
  // Output channels past CoutP (a partial last block) read the last packed
  // column; their results are dropped.
  int wco[TCO];
  [[unroll]] for (int q = 0; q < TCO; ++q) wco[q] = min(co0 + q, p.coutp - 1);
  int iy0 = oy * S - PAD;
  int last_texel = (p.B * p.Cin * p.H * p.W) / 4 - 1;

  float acc[TCO][TP];
  [[unroll]] for (int q = 0; q < TCO; ++q)
    [[unroll]] for (int j = 0; j < TP; ++j) acc[q][j] = 0.0;

  int plane = p.H * p.W;
  int xbase = b * p.Cin * plane;
  int cin4 = (p.Cin + 3) >> 2;
  for (int r = 0; r < cin4 * KH; ++r) {
    int c4 = r / KH, ky = r - c4 * KH;
    int wrow = r * KW;  // packed weight row of (c4, ky, kx = 0)
    int cbase[4];
    [[unroll]] for (int i = 0; i < 4; ++i) cbase[i] = xbase + min(4 * c4 + i, p.Cin - 1) * plane;
    {
      int iy = iy0 + ky;
      bool rowok = iy >= 0 && iy < p.H;
      int roff = clamp(iy, 0, p.H - 1) * p.W;
      // Zero padding. Without padding every input a kept output reads is inside
      // the image (the clamped reads of dropped outputs need no mask).
      bool ok[SEG];
      [[unroll]] for (int j = 0; j < SEG; ++j) ok[j] = PAD == 0 || (rowok && colok[j]);
      // seg[j][i]: channel 4c4+i at column ix0 + j, zero outside the image.
      vec4 seg[SEG];
      [[unroll]] for (int i = 0; i < 4; ++i) {
        int rbase = cbase[i] + roff;
        if (VEC_X == 1) {
          // Texel of segment element 0 starts OFF floats earlier (ix0 - OFF is a multiple of 4).
          int t0 = (rbase + ix0 - OFF) >> 2;
          float raw[4 * NV];
          [[unroll]] for (int v = 0; v < NV; ++v) {
            vec4 q = texelFetch(X, clamp(t0 + (IL == 1 ? 8 * v : v), 0, last_texel));
            raw[4 * v] = q.x, raw[4 * v + 1] = q.y, raw[4 * v + 2] = q.z, raw[4 * v + 3] = q.w;
          }
          [[unroll]] for (int j = 0; j < SEG; ++j)
            seg[j][i] = ok[j] ? raw[OFF + j] : 0.0;
        } else {
          [[unroll]] for (int j = 0; j < SEG; ++j) {
            float v = texelFetch(X, rbase + col[j]).x;
            seg[j][i] = ok[j] ? v : 0.0;
          }
        }
      }
      // A uniform branch rather than a specialization: one compiled variant
      // (seconds of JIT each on lavapipe) serves both.
      if (p.relu != 0)
        [[unroll]] for (int j = 0; j < SEG; ++j) seg[j] = max(seg[j], vec4(0.0));
      [[unroll]] for (int q = 0; q < TCO; ++q) {
        vec4 wv[KW];
        [[unroll]] for (int kx = 0; kx < KW; ++kx) wv[kx] = texelFetch(Wp, (wrow + kx) * p.coutp + wco[q]);
        [[unroll]] for (int j = 0; j < TP; ++j) {
          float s = dot(wv[0], seg[j * S]);
          [[unroll]] for (int kx = 1; kx < KW; ++kx) s += dot(wv[kx], seg[j * S + kx]);
          acc[q][j] += s;
        }
      }
    }
  }

  // Epilogue over a flat copy of the tile in a loop that is not unrolled (one
  // inlined bias/residual/store instead of TCO*TP; shorter JIT). The copy uses
  // constant indices only, so the accumulators stay put above.
  // Epilogue: a loop over the output channels that is not unrolled (one inlined
  // row of bias/residual/stores instead of TCO; shorter JIT), over a flat copy
  // of the tile (constant indices above, so the accumulators stay put).
  float outv[TCO * TP];
  [[unroll]] for (int q = 0; q < TCO; ++q)
    [[unroll]] for (int j = 0; j < TP; ++j) outv[q * TP + j] = acc[q][j];
  int nq = min(TCO, p.Cout - co0);
  if (VEC_Y == 1) {
    [[dont_unroll]] for (int q = 0; q < nq; ++q) {
      int co = co0 + q;
      float bv = p.has_bias != 0 ? texelFetch(Bias, co).x : 0.0;
      int obase = (((b * p.Cout + co) * p.Ho + oy) * p.Wo + ox0) >> 2;
      [[unroll]] for (int j4 = 0; j4 < TP / 4; ++j4) {
        int dx4 = IL == 1 ? 8 * j4 : j4;  // texels from ox0
        if (ox0 + 4 * dx4 >= p.Wo) continue;
        int o = obase + dx4;
        int e = q * TP + 4 * j4;
        vec4 v = vec4(outv[e], outv[e + 1], outv[e + 2], outv[e + 3]) + bv;
        if (p.has_residual != 0) v += texelFetch(R, o);
        if (p.has_residual2 != 0) v += texelFetch(R2, o);
        imageStore(Yv, o, v);
      }
    }
    return;
  }
  [[dont_unroll]] for (int q = 0; q < nq; ++q) {
    int co = co0 + q;
    float bv = p.has_bias != 0 ? texelFetch(Bias, co).x : 0.0;
    int obase = ((b * p.Cout + co) * p.Ho + oy) * p.Wo + ox0;
    [[unroll]] for (int j = 0; j < TP; ++j) {
      int dx = IL == 1 ? (j & 3) + 32 * (j >> 2) : j;
      if (ox0 + dx >= p.Wo) continue;
      int o = obase + dx;
      float v = outv[q * TP + j] + bv;
      if (p.has_residual != 0) v += texelFetch(R, o).x;
      if (p.has_residual2 != 0) v += texelFetch(R2, o).x;
      y[o] = v;
    }
  }
}
