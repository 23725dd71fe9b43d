#include "pipeline/geometry/focal.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "core/error.h"

namespace r3 {

double estimate_focal_weiszfeld(const float* pts3d, int H, int W, double min_factor, double max_factor) {
  if (H <= 0 || W <= 0 || !pts3d)
    throw Error("estimate_focal_weiszfeld: invalid pointmap size " + std::to_string(H) + "x" + std::to_string(W));
  const size_t n = static_cast<size_t>(H) * W;
  std::vector<float> rx(n), ry(n);
  std::vector<double> dot_rp(n), dot_rr(n);
  const float ppx = W / 2.0f, ppy = H / 2.0f;  // exact: W/2 in float32, as torch.tensor((W/2, H/2))
  double sum_rp = 0, sum_rr = 0;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const size_t i = static_cast<size_t>(y) * W + x;
      const float* p = pts3d + 3 * i;
      // float32 division like the official, so overflow and 0/0 become 0 the same way.
      float a = p[0] / p[2], b = p[1] / p[2];
      if (!std::isfinite(a)) a = 0.f;
      if (!std::isfinite(b)) b = 0.f;
      rx[i] = a;
      ry[i] = b;
      const double u = static_cast<float>(x) - ppx, v = static_cast<float>(y) - ppy;
      dot_rp[i] = double(a) * u + double(b) * v;
      dot_rr[i] = double(a) * a + double(b) * b;
      sum_rp += dot_rp[i];
      sum_rr += dot_rr[i];
    }
  double f = sum_rp / sum_rr;  // means: the 1/n factors cancel
  for (int it = 0; it < 10; ++it) {
    double num = 0, den = 0;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const size_t i = static_cast<size_t>(y) * W + x;
        const double du = (static_cast<float>(x) - ppx) - f * rx[i];
        const double dv = (static_cast<float>(y) - ppy) - f * ry[i];
        const double wgt = 1.0 / std::max(std::sqrt(du * du + dv * dv), 1e-8);
        num += wgt * dot_rp[i];
        den += wgt * dot_rr[i];
      }
    f = num / den;
  }
  const double focal_base = std::max(H, W) / (2.0 * std::tan(30.0 * M_PI / 180.0));
  if (!std::isfinite(f))
    throw Error("estimate_focal_weiszfeld: focal undefined for a " + std::to_string(W) + "x" + std::to_string(H) +
                " pointmap (no pixel with finite X/Z, Y/Z)");
  if (f < min_factor * focal_base) f = min_factor * focal_base;
  if (f > max_factor * focal_base) f = max_factor * focal_base;
  return f;
}

}  // namespace r3
