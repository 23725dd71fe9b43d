#version 450
// Bilinear upsampling of NCHW planes with align_corners=True, computed like
// PyTorch's upsample_bilinear2d: src = scale * dst with scale = (in-1)/(out-1)
// rounded to float (on the host), x0 = min(floor(src), in-1),
// l = clamp(src - x0, 0, 1), x1 = x0 + (x0 < in-1), and
// out = ((1-lx) a + lx b) (1-ly) + ((1-lx) c + lx d) ly.
layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;

layout(binding = 0) uniform samplerBuffer X;  // [P, H, W] (P = B*C planes)
layout(binding = 1) writeonly buffer Y { float y[]; };  // [P, Ho, Wo]

layout(push_constant) uniform Params {
  int planes, H, W, Ho, Wo;
  float scale_h, scale_w;
} p;

void main() {
  int i = int(gl_GlobalInvocationID.x) + int(gl_GlobalInvocationID.y) * int(gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  int per_plane = p.Ho * p.Wo;
  if (i >= p.planes * per_plane) return;
  int plane = i / per_plane, q = i % per_plane;
  int oy = q / p.Wo, ox = q % p.Wo;

  float sy = p.scale_h * float(oy);
  int y0 = min(int(floor(sy)), p.H - 1);
  float ly = clamp(sy - float(y0), 0.0, 1.0);
  int y1 = y0 + (y0 < p.H - 1 ? 1 : 0);
  float sx = p.scale_w * float(ox);
  int x0 = min(int(floor(sx)), p.W - 1);
  float lx = clamp(sx - float(x0), 0.0, 1.0);
  int x1 = x0 + (x0 < p.W - 1 ? 1 : 0);

  int base = plane * p.H * p.W;
  float a = texelFetch(X, base + y0 * p.W + x0).x;
  float b = texelFetch(X, base + y0 * p.W + x1).x;
  float c = texelFetch(X, base + y1 * p.W + x0).x;
  float d = texelFetch(X, base + y1 * p.W + x1).x;
  float wx0 = 1.0 - lx, wy0 = 1.0 - ly;
  float top = a * wx0 + b * lx;
  float bot = c * wx0 + d * lx;
  y[i] = top * wy0 + bot * ly;
}
