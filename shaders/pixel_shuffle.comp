#version 450
#extension GL_EXT_samplerless_texture_functions : require
// Linear-head pixel shuffle from token rows: x [B, N=h*w, C*r*r] ->
// y [B, C, h*r, w*r], y[b, c, r*ty+i, r*tx+j] = x[b, ty*w+tx, c*r*r + i*r + j].
layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;

layout(binding = 0) uniform textureBuffer X;
layout(binding = 1) writeonly buffer Y { float y[]; };

layout(push_constant) uniform Params {
  int B, C, h, w, r;
} p;

void main() {
  int i = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  int Ho = p.h * p.r, Wo = p.w * p.r;
  int plane = Ho * Wo;
  if (i >= p.B * p.C * plane) return;
  int bc = i / plane, q = i % plane;
  int b = bc / p.C, c = bc % p.C;
  int oy = q / Wo, ox = q % Wo;
  int ty = oy / p.r, di = oy % p.r;
  int tx = ox / p.r, dj = ox % p.r;
  int rr = p.r * p.r;
  y[i] = texelFetch(X, (b * p.h * p.w + ty * p.w + tx) * (p.C * rr) + c * rr + di * p.r + dj).x;
}
