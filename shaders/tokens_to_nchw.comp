#version 450
#extension GL_EXT_samplerless_texture_functions : require
// Token rows to NCHW ('b (h w) c -> b c h w'): y[b, c, n] = x[b, n, c].
// Each invocation writes TN consecutive pixels of one channel.
#extension GL_EXT_control_flow_attributes : enable
layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;
layout(constant_id = 1) const int TN = 4;

layout(binding = 0) uniform textureBuffer X;  // [B, N, C]
layout(binding = 1) writeonly buffer Y { float y[]; };  // [B, C, N]

layout(push_constant) uniform Params {
  int B, N, C, ntiles;
} p;

void main() {
  int t = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (t >= p.B * p.C * p.ntiles) return;
  int nt = t % p.ntiles;
  int bc = t / p.ntiles;
  int b = bc / p.C, c = bc % p.C;
  [[unroll]] for (int j = 0; j < TN; ++j) {
    int n = nt * TN + j;
    if (n >= p.N) break;
    y[bc * p.N + n] = texelFetch(X, (b * p.N + n) * p.C + c).x;
  }
}
