#include "pipeline/geometry/pnp.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <thread>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "core/parallel.h"

namespace r3 {

namespace {

// One line: OpenCV's exception texts end in a newline, and the reason goes
// into a warning line and the scene metadata.
std::string one_line(std::string text) {
  for (char& c : text)
    if (c == '\n' || c == '\r') c = ' ';
  while (!text.empty() && text.back() == ' ') text.pop_back();
  return text;
}

PnpResult fail(PnpResult r, std::string reason) {
  r.ok = false;
  r.reason = one_line(std::move(reason));
  r.cam_from_world = Rigid3d{};
  r.world_from_cam = Rigid3d{};
  return r;
}

}  // namespace

PnpResult solve_pnp_pointmap(const PointmapView& view, double focal_px, const PnpOptions& options) {
  PnpResult result;
  const int W = view.width, H = view.height;
  if (W <= 0 || H <= 0) return fail(result, "image size " + std::to_string(W) + "x" + std::to_string(H));
  const size_t npix = size_t(W) * size_t(H);
  if (view.xyz_world.size() != npix * 3)
    return fail(result, "pointmap has " + std::to_string(view.xyz_world.size()) + " values, expected " +
                            std::to_string(npix * 3));
  if (!view.conf.empty() && view.conf.size() != npix)
    return fail(result, "confidence has " + std::to_string(view.conf.size()) + " values, expected " +
                            std::to_string(npix));
  if (!std::isfinite(focal_px) || focal_px <= 0) return fail(result, "focal " + std::to_string(focal_px) + " px");

  std::vector<cv::Point3f> object_points;
  std::vector<cv::Point2f> image_points;
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const size_t p = size_t(y) * W + x;
      if (!view.conf.empty() && !(double(view.conf[p]) > options.min_conf)) continue;
      const float* q = &view.xyz_world[p * 3];
      if (!std::isfinite(q[0]) || !std::isfinite(q[1]) || !std::isfinite(q[2])) continue;
      object_points.emplace_back(q[0], q[1], q[2]);
      image_points.emplace_back(float(x), float(y));
    }
  }
  result.num_points = int(object_points.size());
  if (result.num_points < std::max(options.min_points, 4))
    return fail(result, "only " + std::to_string(result.num_points) + " points with conf > " +
                            std::to_string(options.min_conf) + " (need " +
                            std::to_string(std::max(options.min_points, 4)) + ")");

  // K in float32 like the reference (f is float32 there; W/2, H/2 are exact).
  cv::Matx33d K(double(float(focal_px)), 0, W / 2.0, 0, double(float(focal_px)), H / 2.0, 0, 0, 1);
  cv::Mat rvec, tvec;
  std::vector<int> inliers;
  bool solved = false;
  try {
    solved = cv::solvePnPRansac(object_points, image_points, K, cv::noArray(), rvec, tvec,
                                /*useExtrinsicGuess=*/false, options.iterations,
                                float(options.reprojection_error_px), options.confidence, inliers,
                                cv::SOLVEPNP_SQPNP);
  } catch (const cv::Exception& e) {
    return fail(result, std::string("OpenCV: ") + e.what());
  } catch (const std::exception& e) {
    return fail(result, std::string("solvePnPRansac: ") + e.what());
  }
  result.num_inliers = int(inliers.size());
  if (!solved) return fail(result, "RANSAC found no pose (" + std::to_string(result.num_points) + " points)");
  if (rvec.total() != 3 || tvec.total() != 3) return fail(result, "solvePnPRansac returned no rvec/tvec");

  cv::Mat R_cv;
  cv::Rodrigues(rvec, R_cv);
  R_cv.convertTo(R_cv, CV_64F);
  tvec.convertTo(tvec, CV_64F);
  Rigid3d cam_from_world;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) cam_from_world.rotation(r, c) = R_cv.at<double>(r, c);
    cam_from_world.translation(r) = tvec.at<double>(r);
  }
  if (!cam_from_world.rotation.allFinite() || !cam_from_world.translation.allFinite())
    return fail(result, "non-finite pose");
  result.ok = true;
  result.cam_from_world = cam_from_world;
  result.world_from_cam = cam_from_world.inverse();
  return result;
}

std::vector<PnpResult> solve_pnp_all(std::span<const PointmapView> views, double focal_px,
                                     const PnpOptions& options) {
  std::vector<PnpResult> results(views.size());
  if (views.empty()) return results;
  unsigned threads = options.num_threads > 0 ? unsigned(options.num_threads)
                                             : std::max(1u, std::thread::hardware_concurrency());
  threads = std::min<unsigned>(threads, unsigned(views.size()));
  // Each worker solves whole images; solvePnPRansac itself runs serially, and
  // cv::setNumThreads is left alone (it is process-wide).
  std::atomic<size_t> next{0};
  auto work = [&] {
    for (size_t i = next++; i < views.size(); i = next++) {
      try {
        results[i] = solve_pnp_pointmap(views[i], focal_px, options);
      } catch (const std::exception& e) {
        results[i] = fail(PnpResult{}, e.what());
      }
      if (options.on_solved) options.on_solved(i);
    }
  };
  run_on_threads(threads, work);
  return results;
}

}  // namespace r3
