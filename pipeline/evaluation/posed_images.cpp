#include "pipeline/evaluation/posed_images.h"

#include <Eigen/LU>

#include "core/error.h"

namespace r3 {

void check_rotation(const Eigen::Matrix3d& r, const std::string& where) {
  if (!r.allFinite()) throw Error(where + ": the rotation has non-finite entries");
  const double off = (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (off > 1e-4)
    throw Error(where + ": the rotation is not orthonormal (max |R^T R - I| = " + std::to_string(off) +
                "); a rigid camera pose is expected");
  if (r.determinant() < 0) throw Error(where + ": the rotation has determinant < 0 (a reflection)");
}

}  // namespace r3
