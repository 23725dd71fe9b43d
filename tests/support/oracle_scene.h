#pragma once
// The oracle scene of the pipeline tests: the synthetic room seen by n cameras
// on a ring, with the network replaced by the exact world pointmaps (world =
// the root camera's frame, as the network predicts) and a chain tree. Shared by
// test_pipeline_oracle and test_eval_cli (header only, no Vulkan).
#include <cstring>
#include <string>
#include <vector>

#include "pipeline/evaluation/synthetic_scene.h"
#include "pipeline/reconstruction.h"

namespace r3::test {

struct OracleScene {
  Reconstruction rec;
  std::vector<Rigid3d> gt_cam_from_world;  // in the root camera frame
  std::vector<Rigid3d> world_from_cam;     // in the synthetic scene's own world
  double focal = 0, extent = 0;
};

inline OracleScene make_oracle_scene(int n, int W, int H, double focal) {
  OracleScene s;
  const auto scene = SyntheticScene::make_default();
  s.extent = scene.extent();
  s.focal = focal;
  const auto cam = PinholeCamera::from_focal(W, H, focal);
  auto world_from_cams = synthetic_camera_ring(n, 1.2, 0.2, Eigen::Vector3d(0, 0, 0));
  s.world_from_cam = world_from_cams;
  const Rigid3d root_from_world = world_from_cams[0].inverse();
  std::vector<int> parent(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    auto view = render_synthetic_view(scene, cam, world_from_cams[size_t(i)]);
    std::vector<float> pts(view.xyz_world.size());
    for (size_t p = 0; p < pts.size(); p += 3) {
      Eigen::Vector3d x = root_from_world * Eigen::Vector3d(view.xyz_world[p], view.xyz_world[p + 1], view.xyz_world[p + 2]);
      for (int c = 0; c < 3; ++c) pts[p + size_t(c)] = float(x[c]);
    }
    PreprocessedImage im;
    im.name = "view" + std::to_string(i) + ".jpg";
    im.width = W;
    im.height = H;
    im.rgb = cv::Mat(H, W, CV_8UC3);
    std::memcpy(im.rgb.data, view.rgb.data(), view.rgb.size());
    im.to_original = PixelMapping{W, H, W, H, 0, 0, W, H, W, H};
    s.rec.images.push_back(im);
    s.rec.pts3d.push_back(pts);
    s.rec.conf.push_back(std::vector<float>(size_t(W * H), 20.f));
    s.gt_cam_from_world.push_back(world_from_cams[size_t(i)].inverse() * root_from_world.inverse());
    parent[size_t(i)] = i == 0 ? -1 : i - 1;  // a chain, as an MST over a ring would give
  }
  s.rec.tree = tree_from_parents(parent);
  return s;
}

}  // namespace r3::test
