#include "pipeline/geometry/opengl_camera.h"

namespace r3 {

Eigen::Matrix4d world_from_opengl_cam(const Rigid3d& world_from_cam) {
  Rigid3d cvcam_from_glcam;
  cvcam_from_glcam.rotation = opencv_from_opengl_axes();
  return (world_from_cam * cvcam_from_glcam).matrix();
}

}  // namespace r3
