#version 450
#extension GL_EXT_samplerless_texture_functions : require
// Top-left crop of NCHW planes: y[p, r, c] = x[p, r, c] for r < h, c < w.
layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;

layout(binding = 0) uniform textureBuffer X;  // [P, H, W]
layout(binding = 1) writeonly buffer Y { float y[]; };  // [P, h, w]

layout(push_constant) uniform Params {
  int planes, H, W, h, w;
} p;

void main() {
  int i = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  int per_plane = p.h * p.w;
  if (i >= p.planes * per_plane) return;
  int plane = i / per_plane, q = i % per_plane;
  int r = q / p.w, c = q % p.w;
  y[i] = texelFetch(X, (plane * p.H + r) * p.W + c).x;
}
