#pragma once
// Per-image absolute pose from a world-frame pointmap: the official
// DirectRegister PnP (regist3r's pose recovery), cv::solvePnPRansac with SOLVEPNP_SQPNP.
//
// Correspondences: pixel (row y, col x) with raw confidence > min_conf gives
// 2D point (x, y) (integers, float32 as in the reference) and 3D point
// pointmap[y][x]; K = [[f,0,W/2],[0,f,H/2],[0,0,1]], no distortion.
// Deviation from the official code: a failure (too few points, an OpenCV
// exception, RANSAC without a model, non-finite output) is reported with
// ok=false and a reason instead of silently giving the identity pose; and
// non-finite 3D points are dropped before solving.
#include <span>
#include <functional>
#include <string>
#include <vector>

#include "pipeline/geometry/camera.h"
#include "pipeline/geometry/point_cloud.h"

namespace r3 {

struct PnpOptions {
  double min_conf = 6.0;                 // raw confidence threshold (strict >), DirectRegister's min_conf_thr
  int iterations = 100;                  // RANSAC iterationsCount
  double reprojection_error_px = 5.0;    // RANSAC inlier threshold, pixels
  double confidence = 0.99;              // RANSAC confidence (OpenCV default)
  int min_points = 4;                    // fewer correspondences -> ok=false (OpenCV needs >= 4)
  int num_threads = 0;                   // images solved in parallel; 0 = hardware concurrency
  // solve_pnp_all: called (from the worker thread) with each image's index once
  // it is solved, e.g. to hand a memory-mapped pointmap's pages back.
  std::function<void(size_t)> on_solved;
};

struct PnpResult {
  bool ok = false;
  std::string reason;                    // why it failed (empty when ok)
  Rigid3d cam_from_world;                // world -> camera ([R|t] from OpenCV)
  Rigid3d world_from_cam;                // its inverse: the official "pose" (camera -> world)
  int num_points = 0;                    // correspondences passed to RANSAC
  int num_inliers = 0;
};

// One image. `view.conf` may be empty (every pixel is used).
PnpResult solve_pnp_pointmap(const PointmapView& view, double focal_px, const PnpOptions& options = {});

// All images, on `options.num_threads` threads; result i belongs to view i and
// does not depend on the thread count.
std::vector<PnpResult> solve_pnp_all(std::span<const PointmapView> views, double focal_px,
                                     const PnpOptions& options = {});

}  // namespace r3
