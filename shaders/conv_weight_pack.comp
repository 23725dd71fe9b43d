#version 450
#extension GL_EXT_samplerless_texture_functions : require
// Repacks a Conv2d weight [Cout, Cin, T = kh*kw] to [Cin4 = ceil(Cin/4)][T][CoutP][4]
// (CoutP >= Cout; channels past Cin or Cout are zero): texel (c4*T + tap)*CoutP + o
// holds w[o, 4c4..4c4+3, tap], so conv2d.comp reads 4 input channels of one tap
// of one output channel as one RGBA texel.
layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;

layout(binding = 0) uniform textureBuffer W;  // [Cout, Cin, T] R32F
layout(binding = 1) writeonly buffer P { float packed[]; };

layout(push_constant) uniform Params {
  int Cout, Cin, T, CoutP, total;
} p;

void main() {
  int i = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (i >= p.total) return;
  int e = i & 3;
  int r = i >> 2;
  int co = r % p.CoutP;
  r /= p.CoutP;
  int tap = r % p.T;
  int c = (r / p.T) * 4 + e;
  packed[i] = co < p.Cout && c < p.Cin ? texelFetch(W, (co * p.Cin + c) * p.T + tap).x : 0.0;
}
