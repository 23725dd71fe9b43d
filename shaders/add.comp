#version 450
#extension GL_EXT_samplerless_texture_functions : require
// y = a + b elementwise over n floats. VEC4=1 reads RGBA32F texels (n % 4 == 0),
// else R32F; each invocation handles PER consecutive texels.
#extension GL_EXT_control_flow_attributes : enable

layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;
layout(constant_id = 1) const int VEC4 = 1;
layout(constant_id = 2) const int PER = 4;

layout(binding = 0) uniform textureBuffer A;
layout(binding = 1) uniform textureBuffer Bv;
layout(binding = 2) writeonly buffer Y { float y[]; };
layout(binding = 3) writeonly buffer Y4 { vec4 y4[]; };  // the same output as texels (VEC4 writes)

layout(push_constant) uniform Params {
  int texels;  // n / 4 (VEC4) or n
} p;

void main() {
  int inv = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  int t0 = inv * PER;
  [[unroll]] for (int j = 0; j < PER; ++j) {
    int t = t0 + j;
    if (t >= p.texels) return;
    if (VEC4 == 1) {
      y4[t] = texelFetch(A, t) + texelFetch(Bv, t);
    } else {
      y[t] = texelFetch(A, t).x + texelFetch(Bv, t).x;
    }
  }
}
