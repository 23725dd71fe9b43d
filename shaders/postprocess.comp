#version 450
#extension GL_EXT_samplerless_texture_functions : require
// DUSt3R head postprocess (depth_mode 'exp', conf_mode 'exp' with vmin 1):
// head output [B,4,H,W] -> pts3d [B,H,W,3] and conf [B,H,W]:
// v = out[0:3], d = |v|, pts = v / max(d, 1e-8) * expm1(d); conf = 1 + exp(out[3]).
#include "expm1.glsl"

layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;

layout(binding = 0) uniform textureBuffer X;  // [B, 4, H, W]
layout(binding = 1) writeonly buffer Pts { float pts[]; };
layout(binding = 2) writeonly buffer Conf { float conf[]; };

layout(push_constant) uniform Params {
  int B, HW;
} p;

void main() {
  int i = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (i >= p.B * p.HW) return;
  int b = i / p.HW, q = i % p.HW;
  int base = b * 4 * p.HW + q;
  vec3 v = vec3(texelFetch(X, base).x, texelFetch(X, base + p.HW).x, texelFetch(X, base + 2 * p.HW).x);
  float d = sqrt(dot(v, v));
  vec3 dir = v / max(d, 1e-8);
  float s = r3_expm1(d);
  pts[3 * i + 0] = dir.x * s;
  pts[3 * i + 1] = dir.y * s;
  pts[3 * i + 2] = dir.z * s;
  conf[i] = 1.0 + r3_exp(texelFetch(X, base + 3 * p.HW).x);
}
