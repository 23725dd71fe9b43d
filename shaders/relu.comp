#version 450
#extension GL_EXT_samplerless_texture_functions : require
// y = max(x, 0), elementwise (4 values per invocation through RGBA texels when VEC4).
layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;
layout(constant_id = 1) const int VEC4 = 0;

layout(binding = 0) uniform textureBuffer X;
layout(binding = 1) writeonly buffer Y { float y[]; };

layout(push_constant) uniform Params {
  int n;
} p;

void main() {
  int i = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (VEC4 == 1) {
    if (4 * i >= p.n) return;
    vec4 v = max(texelFetch(X, i), vec4(0.0));
    y[4 * i + 0] = v.x;
    y[4 * i + 1] = v.y;
    y[4 * i + 2] = v.z;
    y[4 * i + 3] = v.w;
  } else {
    if (i >= p.n) return;
    y[i] = max(texelFetch(X, i).x, 0.0);
  }
}
