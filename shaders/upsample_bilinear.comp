#version 450
#extension GL_EXT_samplerless_texture_functions : require
// Bilinear upsampling of NCHW planes with align_corners=True, computed like
// PyTorch's upsample_bilinear2d: src = scale * dst with scale = (in-1)/(out-1)
// rounded to float (on the host), x0 = min(floor(src), in-1),
// l = clamp(src - x0, 0, 1), x1 = x0 + (x0 < in-1), and
// out = ((1-lx) a + lx b) (1-ly) + ((1-lx) c + lx d) ly.
// Invocation (x, y, z) writes TX consecutive outputs of row y of plane z: a 3D
// grid avoids integer divisions, which are slow on lavapipe.
#extension GL_EXT_control_flow_attributes : enable
layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;
layout(constant_id = 0) const int TX = 8;     // multiple of 4 when VEC_Y
layout(constant_id = 1) const int VEC_Y = 0;  // Wo % 4 == 0: store RGBA (one slow store per 4 values)

layout(binding = 0) uniform textureBuffer X;  // [P, H, W] (P = B*C planes)
layout(binding = 1) writeonly buffer Y { float y[]; };  // [P, Ho, Wo]
layout(binding = 1) writeonly buffer Y4 { vec4 y4[]; };  // the same, as RGBA

layout(push_constant) uniform Params {
  int planes, H, W, Ho, Wo;
  float scale_h, scale_w;
} p;

void main() {
  int ox0 = int(gl_GlobalInvocationID.x) * TX;
  int oy = int(gl_GlobalInvocationID.y);
  int plane = int(gl_GlobalInvocationID.z);
  if (ox0 >= p.Wo || oy >= p.Ho || plane >= p.planes) return;

  float sy = p.scale_h * float(oy);
  int y0 = min(int(floor(sy)), p.H - 1);
  float ly = clamp(sy - float(y0), 0.0, 1.0);
  int y1 = y0 + (y0 < p.H - 1 ? 1 : 0);
  float wy0 = 1.0 - ly;
  int base = plane * p.H * p.W;
  int row0 = base + y0 * p.W, row1 = base + y1 * p.W;
  int obase = (plane * p.Ho + oy) * p.Wo;

  float v[TX];
  [[unroll]] for (int j = 0; j < TX; ++j) {
    int ox = min(ox0 + j, p.Wo - 1);
    float sx = p.scale_w * float(ox);
    int x0 = min(int(floor(sx)), p.W - 1);
    float lx = clamp(sx - float(x0), 0.0, 1.0);
    int x1 = x0 + (x0 < p.W - 1 ? 1 : 0);
    float wx0 = 1.0 - lx;
    float top = texelFetch(X, row0 + x0).x * wx0 + texelFetch(X, row0 + x1).x * lx;
    float bot = texelFetch(X, row1 + x0).x * wx0 + texelFetch(X, row1 + x1).x * lx;
    v[j] = top * wy0 + bot * ly;
  }
  if (VEC_Y == 1) {
    [[unroll]] for (int j = 0; j < TX; j += 4)
      if (ox0 + j < p.Wo) y4[(obase + ox0 + j) >> 2] = vec4(v[j], v[j + 1], v[j + 2], v[j + 3]);
  } else {
    [[unroll]] for (int j = 0; j < TX; ++j)
      if (ox0 + j < p.Wo) y[obase + ox0 + j] = v[j];
  }
}
