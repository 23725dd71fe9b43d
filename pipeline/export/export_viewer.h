#pragma once
// viewer.html: one self-contained page that opens from disk with no server (a
// file:// URL): the point cloud, the cameras as frusta coloured by tree depth
// (depth_colour, as in scene.glb), the registration tree's edges between camera
// centres, the root marked; orbit, pan and zoom (three.js OrbitControls); a click
// on a camera shows its image name, depth, parent, PnP status and its processed
// image (images/<name>, beside the page).
//
// three.js comes from Debian's libjs-three (r111): three.min.js and
// examples/js/controls/OrbitControls.js are read from `three_js_dir` when the page
// is written and inlined into it. They are read at run time rather than embedded
// in the binary so that the page gets the packaged, security-maintained copy and
// the binary carries no copy of someone else's library; the cost is that the
// package must be installed where viewers are written (check with
// missing_three_js_file before any work). Our own page (pipeline/export/viewer/
// viewer.html) is embedded at build time.
//
// The cloud is drawn as given: the caller subsamples it to a size a browser
// handles (kViewerMaxPoints); the page shows how many of how many it draws.
#include <cstdint>
#include <fstream>
#include <span>
#include <string>

#include "pipeline/export/scene_cameras.h"
#include "pipeline/geometry/point_cloud.h"

namespace r3 {

inline constexpr size_t kViewerMaxPoints = 200000;

// REGIST3R_THREE_JS_DIR when set, else /usr/share/javascript/three.
std::string default_three_js_dir();

// The full path of the first file of three.js the viewer inlines that is not
// in `three_js_dir`; empty when all are there.
std::string missing_three_js_file(const std::string& three_js_dir);

// `total_points`: the size of the cloud `cloud` was subsampled from.
// Throws r3::Error naming a missing three.js file or a path that cannot be written.
void write_viewer_html(const std::string& path, const PointCloud& cloud, size_t total_points,
                       std::span<const SceneCamera> cameras, double frustum_depth, const std::string& three_js_dir);

// The same page for points that are not in memory: `count` points (the drawn
// ones) handed to add() in order, in chunks; close() checks that they all came.
// Throws r3::Error naming a missing three.js file or the path on a write failure.
class ViewerWriter {
 public:
  ViewerWriter(const std::string& path, size_t count, size_t total_points, std::span<const SceneCamera> cameras,
               double frustum_depth, const std::string& three_js_dir);
  void add(const PointCloud& points);
  void close();

 private:
  std::string path_;
  size_t count_, written_ = 0;
  uint64_t rgb_at_ = 0, xyz_at_ = 0;  // file offsets of the two base64 strings
  std::string after_xyz_;             // the page after the points
  std::ofstream out_;
};

}  // namespace r3
