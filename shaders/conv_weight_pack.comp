#version 450
// Repacks a Conv2d weight [Cout, K=Cin*kh*kw] to [K, CoutP] (CoutP >= Cout, the
// extra channels zero), so conv2d.comp reads the output channels of one tap as
// consecutive RGBA texels.
layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;

layout(binding = 0) uniform samplerBuffer W;  // [Cout, K] R32F
layout(binding = 1) writeonly buffer P { float packed[]; };  // [K, CoutP]

layout(push_constant) uniform Params {
  int Cout, K, CoutP;
} p;

void main() {
  int i = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (i >= p.K * p.CoutP) return;
  int k = i / p.CoutP, co = i % p.CoutP;
  packed[i] = co < p.Cout ? texelFetch(W, co * p.K + k).x : 0.0;
}
