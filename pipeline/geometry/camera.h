#pragma once
// Camera intrinsics, rigid poses and the processed→original pixel mapping.
//
// Conventions (the whole pipeline uses them):
// - Camera frame is OpenCV's: x right, y down, z forward (looking direction).
// - A pose is a Rigid3d named `b_from_a`: x_b = rotation * x_a + translation.
//   `cam_from_world` is the extrinsic (world→camera, what PnP and COLMAP give),
//   `world_from_cam` its inverse (camera→world, what the official code stores
//   as "pose"; its translation is the camera centre in world units).
// - Pixel coordinates: pixel (row y, col x) has its centre at the continuous
//   coordinate (x, y), integers, as in DUSt3R (`pp = (W/2, H/2)`). COLMAP puts
//   pixel centres at (x+0.5, y+0.5); the COLMAP writer converts (see export_colmap.h).
// - World units are whatever the reconstruction uses (arbitrary scale for
//   predicted pointmaps); focal lengths and principal points are in pixels.
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace r3 {

struct PinholeCamera {
  int width = 0, height = 0;   // processed image size, pixels
  double fx = 0, fy = 0;       // focal lengths, pixels
  double cx = 0, cy = 0;       // principal point, pixels (integer-centre convention)

  // The official DirectRegister camera: one focal, pp = (W/2, H/2).
  static PinholeCamera from_focal(int width, int height, double focal_px) {
    return {width, height, focal_px, focal_px, width / 2.0, height / 2.0};
  }
  Eigen::Matrix3d K() const {
    Eigen::Matrix3d k = Eigen::Matrix3d::Identity();
    k(0, 0) = fx;
    k(1, 1) = fy;
    k(0, 2) = cx;
    k(1, 2) = cy;
    return k;
  }
  // Pixel coordinates of a camera-frame point (z > 0 assumed by the caller).
  Eigen::Vector2d project(const Eigen::Vector3d& p_cam) const {
    return {fx * p_cam.x() / p_cam.z() + cx, fy * p_cam.y() / p_cam.z() + cy};
  }
};

// Rigid transform b_from_a (see the naming convention above).
struct Rigid3d {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d operator*(const Eigen::Vector3d& x_a) const { return rotation * x_a + translation; }
  // (c_from_b * b_from_a) = c_from_a
  Rigid3d operator*(const Rigid3d& b_from_a) const {
    return {rotation * b_from_a.rotation, rotation * b_from_a.translation + translation};
  }
  Rigid3d inverse() const {
    Eigen::Matrix3d rt = rotation.transpose();
    return {rt, -(rt * translation)};
  }
  Eigen::Matrix4d matrix() const {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.topLeftCorner<3, 3>() = rotation;
    m.topRightCorner<3, 1>() = translation;
    return m;
  }
  // Takes the top 3x4 block; the caller guarantees a rotation in the 3x3 part.
  static Rigid3d from_matrix(const Eigen::Matrix4d& m) {
    return {m.topLeftCorner<3, 3>(), m.topRightCorner<3, 1>()};
  }
  // Unit quaternion of `rotation` (w >= 0, Hamilton, the COLMAP convention).
  Eigen::Quaterniond quaternion() const {
    Eigen::Quaterniond q(rotation);
    q.normalize();
    if (q.w() < 0) q.coeffs() *= -1;
    return q;
  }
};

// Camera centre in world coordinates from an extrinsic cam_from_world.
inline Eigen::Vector3d camera_center(const Rigid3d& cam_from_world) {
  return -(cam_from_world.rotation.transpose() * cam_from_world.translation);
}

// Maps processed-image pixel coordinates to the original (decoded) image:
//   x_orig = scale_x * x_proc + offset_x,  y_orig = scale_y * y_proc + offset_y
// in continuous coordinates whose origin is the top-left CORNER of the image
// (pixel i spans [i, i+1)), the same frame for both images. Preprocessing that
// resizes orig (W0,H0) to (W1,H1) then crops `crop_left, crop_top` pixels gives
// scale = W0/W1, H0/H1 and offset = crop * scale (see from_resize_crop).
// For an integer pixel centre index x of the processed image use x + 0.5.
struct PixelToOriginal {
  int orig_width = 0, orig_height = 0;   // original image size, pixels
  double scale_x = 1, scale_y = 1;       // original pixels per processed pixel
  double offset_x = 0, offset_y = 0;     // original pixels

  static PixelToOriginal from_resize_crop(int orig_w, int orig_h, int resized_w, int resized_h,
                                          double crop_left, double crop_top) {
    PixelToOriginal m;
    m.orig_width = orig_w;
    m.orig_height = orig_h;
    m.scale_x = double(orig_w) / resized_w;
    m.scale_y = double(orig_h) / resized_h;
    m.offset_x = crop_left * m.scale_x;
    m.offset_y = crop_top * m.scale_y;
    return m;
  }
  Eigen::Vector2d to_original(const Eigen::Vector2d& xy_proc) const {
    return {scale_x * xy_proc.x() + offset_x, scale_y * xy_proc.y() + offset_y};
  }
};

// One registered image: name (file name of the processed image, e.g. "0003.png"),
// camera at processed resolution and its extrinsic.
struct RegisteredImage {
  std::string name;
  PinholeCamera camera;
  Rigid3d cam_from_world;
  PixelToOriginal to_original;   // used by cameras.json
};

}  // namespace r3
