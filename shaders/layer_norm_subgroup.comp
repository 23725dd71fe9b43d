#version 450
#extension GL_EXT_samplerless_texture_functions : require
// LayerNorm over the last dim, one subgroup per row: the GPU variant of
// layer_norm.comp (same statistics: corrected two-pass in fp32, see there).
// Lane l of a subgroup takes elements l, l + S, ... (S = gl_SubgroupSize), so
// adjacent lanes read adjacent texels; the sums are subgroupAdd reductions.
// Row r = workgroup * gl_NumSubgroups + subgroup: the host sizes the dispatch
// for the device's reported subgroup size; a smaller actual size only means
// more rows per workgroup (rows past M return, whole subgroups at a time, so
// the reductions always see full subgroups).
// In place (y = x) is safe: each lane writes only elements it alone reads.
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require

layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;
layout(constant_id = 1) const int VEC4 = 1;

layout(binding = 0) uniform textureBuffer X;      // [M, C]
layout(binding = 1) uniform textureBuffer G;      // [C]
layout(binding = 2) uniform textureBuffer Bt;     // [C]
layout(binding = 3) writeonly buffer Y { float y[]; };    // [M, C]
layout(binding = 4) writeonly buffer Y4 { vec4 y4[]; };   // the same output as texels (VEC4 writes)

layout(push_constant) uniform Params {
  int M, C;
  float eps;
} p;

void main() {
  const int wg = int(gl_WorkGroupID.x) + int(gl_WorkGroupID.y) * int(gl_NumWorkGroups.x);
  const int row = wg * int(gl_NumSubgroups) + int(gl_SubgroupID);
  if (row >= p.M) return;
  const int lane = int(gl_SubgroupInvocationID), S = int(gl_SubgroupSize);
  float inv_c = 1.0 / float(p.C);
  if (VEC4 == 1) {
    int C4 = p.C >> 2;
    int base = row * C4;
    vec4 s = vec4(0.0);
    for (int k = lane; k < C4; k += S) s += texelFetch(X, base + k);
    float mean = subgroupAdd(s.x + s.y + s.z + s.w) * inv_c;
    vec4 s1 = vec4(0.0), q = vec4(0.0);
    for (int k = lane; k < C4; k += S) {
      vec4 d = texelFetch(X, base + k) - mean;
      s1 += d;
      q += d * d;
    }
    float corr = subgroupAdd(s1.x + s1.y + s1.z + s1.w) * inv_c;
    float var = max(subgroupAdd(q.x + q.y + q.z + q.w) * inv_c - corr * corr, 0.0);
    float rstd = 1.0 / sqrt(var + p.eps);
    for (int k = lane; k < C4; k += S)
      y4[base + k] = ((texelFetch(X, base + k) - mean) - corr) * rstd * texelFetch(G, k) + texelFetch(Bt, k);
  } else {
    int base = row * p.C;
    float s = 0.0;
    for (int k = lane; k < p.C; k += S) s += texelFetch(X, base + k).x;
    float mean = subgroupAdd(s) * inv_c;
    float s1 = 0.0, q = 0.0;
    for (int k = lane; k < p.C; k += S) {
      float d = texelFetch(X, base + k).x - mean;
      s1 += d;
      q += d * d;
    }
    float corr = subgroupAdd(s1) * inv_c;
    float var = max(subgroupAdd(q) * inv_c - corr * corr, 0.0);
    float rstd = 1.0 / sqrt(var + p.eps);
    for (int k = lane; k < p.C; k += S)
      y[base + k] = ((texelFetch(X, base + k).x - mean) - corr) * rstd * texelFetch(G, k).x + texelFetch(Bt, k).x;
  }
}
