#include "pipeline/evaluation/synthetic_scene.h"

#include <cmath>
#include <limits>

#include "core/error.h"

namespace r3 {

namespace {

constexpr double kPi = 3.14159265358979323846;

std::array<uint8_t, 3> shade(const std::array<uint8_t, 3>& base, double factor) {
  std::array<uint8_t, 3> c;
  for (int k = 0; k < 3; ++k) c[k] = uint8_t(std::clamp(std::lround(base[k] * factor), 0l, 255l));
  return c;
}

// Wall colour: one base colour per face, checkerboard on the face's two in-plane axes.
std::array<uint8_t, 3> wall_color(int face, const Eigen::Vector3d& p, double checker) {
  static const std::array<uint8_t, 3> bases[6] = {{220, 180, 140}, {140, 200, 220}, {180, 220, 140},
                                                  {220, 140, 200}, {200, 200, 200}, {120, 140, 220}};
  const int axis = face / 2;
  const int u = (axis + 1) % 3, v = (axis + 2) % 3;
  const long cu = long(std::floor(p[u] / checker)), cv = long(std::floor(p[v] / checker));
  const bool dark = ((cu + cv) & 1) != 0;
  return shade(bases[face], dark ? 0.55 : 1.0);
}

// Sphere colour: its base colour in latitude/longitude stripes.
std::array<uint8_t, 3> sphere_color(const SyntheticSphere& s, const Eigen::Vector3d& p) {
  const Eigen::Vector3d n = (p - s.center) / s.radius;
  const double lon = std::atan2(n.z(), n.x()), lat = std::asin(std::clamp(n.y(), -1.0, 1.0));
  const long a = long(std::floor(lon / (kPi / 8))), b = long(std::floor(lat / (kPi / 8)));
  return shade(s.color, ((a + b) & 1) ? 0.6 : 1.0);
}

}  // namespace

SyntheticScene SyntheticScene::make_default() {
  SyntheticScene s;
  s.spheres = {
      {Eigen::Vector3d(0.0, 0.2, 0.0), 0.6, {210, 60, 50}},
      {Eigen::Vector3d(-0.9, -0.6, 0.7), 0.35, {50, 170, 70}},
      {Eigen::Vector3d(0.8, 0.5, -0.6), 0.4, {60, 80, 210}},
  };
  return s;
}

SyntheticView render_synthetic_view(const SyntheticScene& scene, const PinholeCamera& camera,
                                    const Rigid3d& world_from_cam) {
  const int W = camera.width, H = camera.height;
  if (W <= 0 || H <= 0 || W > 16384 || H > 16384 || !(camera.fx > 0) || !(camera.fy > 0))
    throw Error("render_synthetic_view: bad camera " + std::to_string(W) + "x" + std::to_string(H));
  const Eigen::Vector3d eye = world_from_cam.translation;
  for (int a = 0; a < 3; ++a)
    if (!(eye[a] > scene.box_min[a] && eye[a] < scene.box_max[a]))
      throw Error("render_synthetic_view: camera centre is outside the box");
  for (const auto& s : scene.spheres)
    if ((eye - s.center).norm() <= s.radius) throw Error("render_synthetic_view: camera centre is inside a sphere");

  SyntheticView v;
  v.camera = camera;
  v.world_from_cam = world_from_cam;
  const size_t npix = size_t(W) * size_t(H);
  v.xyz_world.resize(npix * 3);
  v.xyz_cam.resize(npix * 3);
  v.depth.resize(npix);
  v.rgb.resize(npix * 3);
  v.surface.resize(npix);
  const Eigen::Matrix3d& R = world_from_cam.rotation;
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      // Ray with camera-frame direction (.., .., 1): the ray parameter is the depth.
      const Eigen::Vector3d d_cam((x - camera.cx) / camera.fx, (y - camera.cy) / camera.fy, 1.0);
      const Eigen::Vector3d d = R * d_cam;
      double t_best = std::numeric_limits<double>::infinity();
      int surface = 0;
      for (int a = 0; a < 3; ++a) {
        if (d[a] == 0) continue;
        const bool positive = d[a] > 0;
        const double t = ((positive ? scene.box_max[a] : scene.box_min[a]) - eye[a]) / d[a];
        if (t > 0 && t < t_best) {
          t_best = t;
          surface = -1 - (a * 2 + (positive ? 1 : 0));
        }
      }
      for (size_t k = 0; k < scene.spheres.size(); ++k) {
        const SyntheticSphere& s = scene.spheres[k];
        const Eigen::Vector3d oc = eye - s.center;
        const double A = d.squaredNorm(), B = oc.dot(d), C = oc.squaredNorm() - s.radius * s.radius;
        const double disc = B * B - A * C;
        if (disc < 0) continue;
        // Smaller root, computed without cancellation (C > 0 outside the sphere, so both roots share a sign).
        const double q = -(B + std::copysign(std::sqrt(disc), B));
        double t0 = q / A, t1 = C / q;
        if (t0 > t1) std::swap(t0, t1);
        const double t = t0 > 0 ? t0 : t1;
        if (t > 0 && t < t_best) {
          t_best = t;
          surface = int(k);
        }
      }
      const size_t p = size_t(y) * W + x;
      const Eigen::Vector3d pw = eye + t_best * d;
      const Eigen::Vector3d pc = t_best * d_cam;
      for (int k = 0; k < 3; ++k) {
        v.xyz_world[p * 3 + k] = float(pw[k]);
        v.xyz_cam[p * 3 + k] = float(pc[k]);
      }
      v.depth[p] = float(t_best);
      v.surface[p] = surface;
      const auto c = surface >= 0 ? sphere_color(scene.spheres[size_t(surface)], pw)
                                  : wall_color(-1 - surface, pw, scene.checker_size);
      for (int k = 0; k < 3; ++k) v.rgb[p * 3 + k] = c[k];
    }
  }
  return v;
}

Rigid3d look_at(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up_world) {
  const Eigen::Vector3d f = target - eye;
  if (!(f.norm() > 0)) throw Error("look_at: eye equals target");
  const Eigen::Vector3d z = f.normalized();
  Eigen::Vector3d down = -(up_world - up_world.dot(z) * z);
  if (!(down.norm() > 1e-9)) throw Error("look_at: up is parallel to the viewing direction");
  const Eigen::Vector3d y = down.normalized();
  const Eigen::Vector3d x = y.cross(z);
  Rigid3d world_from_cam;
  world_from_cam.rotation.col(0) = x;
  world_from_cam.rotation.col(1) = y;
  world_from_cam.rotation.col(2) = z;
  world_from_cam.translation = eye;
  return world_from_cam;
}

std::vector<Rigid3d> synthetic_camera_ring(int n, double radius, double height, const Eigen::Vector3d& target) {
  if (n <= 0) throw Error("synthetic_camera_ring: n = " + std::to_string(n));
  std::vector<Rigid3d> poses;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * kPi * i / n + 0.3;
    const Eigen::Vector3d eye(radius * std::cos(a), height + 0.15 * std::sin(3.0 * a), radius * std::sin(a));
    const Eigen::Vector3d tgt = target + Eigen::Vector3d(0.1 * std::sin(2.0 * a), 0.05 * std::cos(a), 0.1 * std::cos(2.0 * a));
    poses.push_back(look_at(eye, tgt));
  }
  return poses;
}

}  // namespace r3
