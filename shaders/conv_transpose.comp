#version 450
#extension GL_EXT_samplerless_texture_functions : require
// Transposed convolution with kernel = stride and no padding (PyTorch
// ConvTranspose2d, weight [Cin, Cout, S, S]): every input pixel expands to its
// own SxS output block, out[b,o,S*y+i,S*x+j] = bias[o] + sum_c x[b,c,y,x] Wt[c,o,i,j].
// For a fixed (i,j) that is a 1x1 convolution, so each invocation computes a
// TCO x TP register tile: TCO output channels by TP input pixels (flattened) at
// one (i,j). Loads through R32F texel buffers.
#extension GL_EXT_control_flow_attributes : enable

layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;
layout(constant_id = 1) const int TCO = 8;
layout(constant_id = 2) const int TP = 8;

layout(binding = 0) uniform textureBuffer X;     // [B, Cin, H, W]
layout(binding = 1) uniform textureBuffer Wt;    // [Cin, Cout, S, S]
layout(binding = 2) uniform textureBuffer Bias;  // [Cout]
layout(binding = 3) writeonly buffer Y { float y[]; };  // [B, Cout, S*H, S*W]

layout(push_constant) uniform Params {
  int B, Cin, H, W;
  int Cout, S;
  int ptiles, co_blocks, tiles;
  int has_bias;
} p;

void main() {
  int t = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (t >= p.tiles) return;
  int SS = p.S * p.S;
  int pt = t % p.ptiles;
  t /= p.ptiles;
  int ij = t % SS;
  t /= SS;
  int cob = t % p.co_blocks;
  int b = t / p.co_blocks;
  int HW = p.H * p.W;
  int p0 = pt * TP;
  int co0 = cob * TCO;

  int px[TP];
  [[unroll]] for (int j = 0; j < TP; ++j) px[j] = min(p0 + j, HW - 1);
  int wo[TCO];
  [[unroll]] for (int i = 0; i < TCO; ++i) wo[i] = min(co0 + i, p.Cout - 1) * SS + ij;

  float acc[TCO][TP];
  [[unroll]] for (int i = 0; i < TCO; ++i)
    [[unroll]] for (int j = 0; j < TP; ++j) acc[i][j] = 0.0;

  int xbase = b * p.Cin * HW;
  int wstride = p.Cout * SS;
  for (int c = 0; c < p.Cin; ++c) {
    float xv[TP];
    [[unroll]] for (int j = 0; j < TP; ++j) xv[j] = texelFetch(X, xbase + c * HW + px[j]).x;
    [[unroll]] for (int i = 0; i < TCO; ++i) {
      float wv = texelFetch(Wt, c * wstride + wo[i]).x;
      [[unroll]] for (int j = 0; j < TP; ++j) acc[i][j] += xv[j] * wv;
    }
  }

  int di = ij / p.S, dj = ij % p.S;
  int Ho = p.H * p.S, Wo = p.W * p.S;
  [[unroll]] for (int i = 0; i < TCO; ++i) {
    int co = co0 + i;
    if (co >= p.Cout) break;
    float bv = p.has_bias != 0 ? texelFetch(Bias, co).x : 0.0;
    int obase = (b * p.Cout + co) * Ho * Wo;
    [[unroll]] for (int j = 0; j < TP; ++j) {
      int q = p0 + j;
      if (q >= HW) break;
      int yy = q / p.W, xx = q % p.W;
      y[obase + (yy * p.S + di) * Wo + xx * p.S + dj] = acc[i][j] + bv;
    }
  }
}
