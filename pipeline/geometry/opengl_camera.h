#pragma once
// The pipeline's camera axes are OpenCV's (x right, y down, z forward; camera.h).
// nerfstudio / instant-ngp transforms.json, glTF cameras and three.js use
// OpenGL's (x right, y up, z back: the camera looks down -z). The two differ by
// a rotation of 180 degrees about x, diag(1, -1, -1), its own inverse; this is
// the one place that conversion is written.
#include <Eigen/Core>

#include "pipeline/geometry/camera.h"

namespace r3 {

// Maps OpenGL camera axes to OpenCV camera axes (and back: it is self-inverse).
inline Eigen::Matrix3d opencv_from_opengl_axes() { return Eigen::Vector3d(1, -1, -1).asDiagonal(); }

// Camera-to-world of the camera whose OpenCV-axes pose is `world_from_cam`,
// expressed with OpenGL camera axes: world_from_cam * diag(1, -1, -1, 1). The
// world frame is left as it is (columns 1 and 2 flip sign, the centre stays);
// this is transform_matrix in transforms.json and a glTF camera node's matrix.
Eigen::Matrix4d world_from_opengl_cam(const Rigid3d& world_from_cam);

}  // namespace r3
