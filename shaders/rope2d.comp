#version 450
#extension GL_EXT_samplerless_texture_functions : require
// 2D RoPE in place (croco RoPE2D / cuRoPE): per head of D dims, dims [0, D/2)
// rotate with the token's row y = n / grid_w and dims [D/2, D) with its column
// x = n % grid_w. Within a half u of Q2 = D/2 dims and Q = D/4: element i pairs
// with i + Q (rotate_half, not interleaved):
//   u'[i]   = u[i]   cos - u[i+Q] sin
//   u'[i+Q] = u[i+Q] cos + u[i]   sin,   angle = pos * base^(-i/Q).
// cos/sin come from a table [pos][cos|sin][Q] computed on the host from fp32
// angles. One invocation per (row, head, half). The tensor is read through a
// texel view and written through a storage view of the same memory: each
// element is read and then written by one invocation only.
#extension GL_EXT_control_flow_attributes : enable

layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;
layout(constant_id = 1) const int VEC4 = 1;  // Q % 4 == 0, offsets and strides multiples of 4

layout(binding = 0) uniform textureBuffer Tin;     // the tokens (read view)
layout(binding = 1) uniform textureBuffer Table;   // [P][2][Q]
layout(binding = 2) writeonly buffer Tout { float t[]; };   // the same tokens (write view)
layout(binding = 3) writeonly buffer Tout4 { vec4 t4[]; };  // the same tokens as texels (VEC4 writes)

layout(push_constant) uniform Params {
  int rows;             // batch * tokens_per_image
  int tokens_per_image;
  int grid_w;
  int row_stride;       // floats per row
  int col_offset;       // first rotated column
  int num_heads;
  int quarter;          // Q = head_dim / 4
} p;

void main() {
  int inv = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (inv >= p.rows * p.num_heads * 2) return;
  int half_ = inv & 1;
  int rh = inv >> 1;
  int head = rh % p.num_heads;
  int row = rh / p.num_heads;
  int n = row % p.tokens_per_image;
  int pos = half_ == 0 ? n / p.grid_w : n % p.grid_w;
  int Q = p.quarter;
  int base = row * p.row_stride + p.col_offset + head * 4 * Q + half_ * 2 * Q;
  int tab = pos * 2 * Q;
  if (VEC4 == 1) {
    int Q4 = Q >> 2;
    for (int i4 = 0; i4 < Q4; ++i4) {
      vec4 a = texelFetch(Tin, (base >> 2) + i4);
      vec4 b = texelFetch(Tin, ((base + Q) >> 2) + i4);
      vec4 c = texelFetch(Table, (tab >> 2) + i4);
      vec4 s = texelFetch(Table, ((tab + Q) >> 2) + i4);
      vec4 ra = a * c - b * s;
      vec4 rb = b * c + a * s;
      t4[(base >> 2) + i4] = ra;
      t4[((base + Q) >> 2) + i4] = rb;
    }
  } else {
    for (int i = 0; i < Q; ++i) {
      float a = texelFetch(Tin, base + i).x;
      float b = texelFetch(Tin, base + Q + i).x;
      float c = texelFetch(Table, tab + i).x;
      float s = texelFetch(Table, tab + Q + i).x;
      t[base + i] = a * c - b * s;
      t[base + Q + i] = b * c + a * s;
    }
  }
}
