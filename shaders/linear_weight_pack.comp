#version 450
#extension GL_EXT_samplerless_texture_functions : require
// Repacks a Linear weight W[N, K] (PyTorch layout) to [K4][NP][4] (K4 =
// ceil(K/4), NP = N rounded up to 32, padding zero): float (k4*NP + slot)*4 + c
// holds W[n, 4*k4 + c] for the column n in that slot (linear_weight_layout.h:
// slot 8c' + l of each block of 32 holds column 4l + c'). The device-side twin
// of pack_linear_weight().
layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;

layout(binding = 0) uniform textureBuffer W;  // [N, K] R32F / R16F
layout(binding = 1) writeonly buffer P { float packed[]; };

layout(push_constant) uniform Params {
  int N, K, NP, total;  // total = K4 * NP * 4
} p;

void main() {
  int i = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (i >= p.total) return;
  int c = i & 3, t = i >> 2;
  int slot = t % p.NP, k = (t / p.NP) * 4 + c;
  int n = (slot & ~31) | ((slot & 7) << 2) | ((slot >> 3) & 3);
  packed[i] = (n < p.N && k < p.K) ? texelFetch(W, n * p.K + k).x : 0.0;
}
