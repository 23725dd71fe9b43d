#version 450
#extension GL_EXT_samplerless_texture_functions : require
// LayerNorm over the last dim: y = (x - mean) / sqrt(var + eps) * gamma + beta,
// biased variance, as torch.nn.LayerNorm. One invocation per row of C values;
// corrected two-pass statistics in fp32: pass 1 gives a mean m0, pass 2 sums
// the deviations d = x - m0 and their squares; the residual sum(d)/C refines
// the mean below m0's rounding (matters when |mean| >> std) and
// var = sum(d^2)/C - (sum(d)/C)^2 has no cancellation. VEC4=1 reads x, gamma and beta as
// RGBA32F texels (C % 4 == 0), else R32F.
#extension GL_EXT_control_flow_attributes : enable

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
  int row = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (row >= p.M) return;
  float inv_c = 1.0 / float(p.C);
  if (VEC4 == 1) {
    int C4 = p.C >> 2;
    int base = row * C4;
    vec4 s = vec4(0.0);
    for (int k = 0; k < C4; ++k) s += texelFetch(X, base + k);
    float mean = (s.x + s.y + s.z + s.w) * inv_c;
    vec4 s1 = vec4(0.0), q = vec4(0.0);
    for (int k = 0; k < C4; ++k) {
      vec4 d = texelFetch(X, base + k) - mean;
      s1 += d;
      q += d * d;
    }
    float corr = (s1.x + s1.y + s1.z + s1.w) * inv_c;
    float var = max((q.x + q.y + q.z + q.w) * inv_c - corr * corr, 0.0);
    float rstd = 1.0 / sqrt(var + p.eps);
    for (int k = 0; k < C4; ++k) {
      vec4 v = ((texelFetch(X, base + k) - mean) - corr) * rstd * texelFetch(G, k) + texelFetch(Bt, k);
      y4[base + k] = v;
    }
  } else {
    int base = row * p.C;
    float s = 0.0;
    for (int k = 0; k < p.C; ++k) s += texelFetch(X, base + k).x;
    float mean = s * inv_c;
    float s1 = 0.0, q = 0.0;
    for (int k = 0; k < p.C; ++k) {
      float d = texelFetch(X, base + k).x - mean;
      s1 += d;
      q += d * d;
    }
    float corr = s1 * inv_c;
    float var = max(q * inv_c - corr * corr, 0.0);
    float rstd = 1.0 / sqrt(var + p.eps);
    for (int k = 0; k < p.C; ++k)
      y[base + k] = ((texelFetch(X, base + k).x - mean) - corr) * rstd * texelFetch(G, k).x + texelFetch(Bt, k).x;
  }
}
