// The formats users load next: the OpenCV -> OpenGL camera conversion, scene.glb
// (read back with tinygltf, and the Khronos validator when installed),
// transforms.json (read back against the cameras) and viewer.html (its inlined
// parts; the browser test is test_viewer_browser).
#include <gtest/gtest.h>

#include <random>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "core/error.h"
#include "pipeline/evaluation/synthetic_scene.h"
#include "pipeline/export/export_glb.h"
#include "pipeline/export/export_transforms_json.h"
#include "pipeline/export/export_viewer.h"
#include "pipeline/export/scene_cameras.h"
#include "pipeline/geometry/opengl_camera.h"
#include "tests/support/scene_files.h"
#include "tests/support/scratch_dir.h"

namespace r3 {
namespace {

namespace fs = std::filesystem;


// A few cameras on a ring in the synthetic room, their views' points as the cloud,
// and a registration tree over them (a chain: 0 the root, i's parent i-1).
struct Scene {
  std::vector<SyntheticView> views;
  std::vector<RegisteredImage> images;
  std::vector<SceneCamera> cameras;
  PointCloud cloud;
};

Scene make_scene(int n = 4, int W = 32, int H = 24) {
  Scene s;
  const SyntheticScene room = SyntheticScene::make_default();
  const auto poses = synthetic_camera_ring(n, 1.2, 0.1, Eigen::Vector3d::Zero());
  std::vector<PointmapView> pointmaps;
  for (int i = 0; i < n; ++i) {
    const PinholeCamera cam = PinholeCamera::from_focal(W, H, 30.0);
    s.views.push_back(render_synthetic_view(room, cam, poses[size_t(i)]));
    RegisteredImage im;
    im.name = "view_" + std::to_string(i) + ".png";
    im.camera = cam;
    im.cam_from_world = s.views.back().cam_from_world();
    s.images.push_back(im);
    SceneCamera sc;
    sc.name = "input_" + std::to_string(i) + ".jpg";
    sc.image_file = "images/" + im.name;
    sc.parent = i - 1;
    sc.depth = i;
    sc.registered = true;
    sc.camera = cam;
    sc.cam_from_world = im.cam_from_world;
    s.cameras.push_back(sc);
  }
  for (const auto& v : s.views) pointmaps.push_back(v.view());
  s.cloud = gather_point_cloud(pointmaps);
  return s;
}

TEST(OpenGlCamera, FlipsTheCameraAxesAndKeepsTheCentre) {
  const Rigid3d world_from_cam = look_at({0.3, -0.2, 1.0}, {0, 0, 0}, {0, -1, 0});
  const Eigen::Matrix4d gl = world_from_opengl_cam(world_from_cam);
  const Eigen::Matrix4d cv = world_from_cam.matrix();
  EXPECT_LT((gl.col(0) - cv.col(0)).norm(), 1e-15);
  EXPECT_LT((gl.col(1) + cv.col(1)).norm(), 1e-15);
  EXPECT_LT((gl.col(2) + cv.col(2)).norm(), 1e-15);
  EXPECT_LT((gl.col(3) - cv.col(3)).norm(), 1e-15);
  const double det = gl.topLeftCorner<3, 3>().determinant();
  EXPECT_NEAR(det, 1.0, 1e-12);  // still a rotation
  // A point the OpenCV camera sees ahead (z > 0) and below the centre (y > 0)
  // lies ahead of the OpenGL camera (z < 0) and below it (y < 0).
  const Eigen::Vector3d p_cv(0.1, 0.2, 2.0);
  const Eigen::Vector3d p_world = world_from_cam * p_cv;
  const Eigen::Vector3d p_gl = (gl.inverse() * p_world.homogeneous()).head<3>();
  EXPECT_LT((p_gl - Eigen::Vector3d(0.1, -0.2, -2.0)).norm(), 1e-12);
  EXPECT_EQ(opencv_from_opengl_axes() * opencv_from_opengl_axes(), Eigen::Matrix3d::Identity());
}

// The median by bisection is the element nth_element picks from the whole
// list, on odd sizes, with duplicates (distance 0, left out) and NaN centres.
TEST(SceneCameras, MedianCentreDistanceIsTheListsMedian) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  for (int n : {0, 1, 2, 3, 17, 61, 127}) {
    std::vector<Eigen::Vector3d> c;
    for (int i = 0; i < n; ++i) c.emplace_back(u(rng), u(rng), 1e-3 * u(rng));
    if (n > 3) c[2] = c[1];                                         // a duplicate
    if (n > 5) c[4] = Eigen::Vector3d(std::nan(""), 0.0, 0.0);     // no pose
    std::vector<double> d;
    for (size_t i = 0; i < c.size(); ++i)
      for (size_t j = i + 1; j < c.size(); ++j) {
        const double x = (c[i] - c[j]).norm();
        if (std::isfinite(x) && x > 0) d.push_back(x);
      }
    const auto median = median_centre_distance(c);
    if (d.empty()) {
      EXPECT_FALSE(median.has_value()) << n;
      continue;
    }
    std::nth_element(d.begin(), d.begin() + std::ptrdiff_t(d.size() / 2), d.end());
    ASSERT_TRUE(median.has_value()) << n;
    EXPECT_EQ(*median, d[d.size() / 2]) << n;  // the same double
  }
}

TEST(SceneCameras, FrustumDepthAndCorners) {
  const Scene s = make_scene(4);
  // A tenth of the median distance between centres.
  std::vector<double> d;
  for (size_t i = 0; i < s.images.size(); ++i)
    for (size_t j = i + 1; j < s.images.size(); ++j)
      d.push_back((camera_center(s.images[i].cam_from_world) - camera_center(s.images[j].cam_from_world)).norm());
  std::sort(d.begin(), d.end());
  EXPECT_DOUBLE_EQ(frustum_depth(s.cameras, s.cloud), 0.1 * d[d.size() / 2]);
  // One camera: from the cloud's extent; nothing: a fixed size.
  EXPECT_GT(frustum_depth(std::span(s.cameras).first(1), s.cloud), 0.0);
  EXPECT_EQ(frustum_depth({}, PointCloud{}), 0.1);
  // The corners project to the image corners.
  const PinholeCamera& cam = s.cameras[0].camera;
  const auto corners = frustum_corners_cam(cam, 2.0);
  EXPECT_LT((cam.project(corners[0]) - Eigen::Vector2d(-0.5, -0.5)).norm(), 1e-12);
  EXPECT_LT((cam.project(corners[2]) - Eigen::Vector2d(cam.width - 0.5, cam.height - 0.5)).norm(), 1e-12);
  for (const auto& c : corners) EXPECT_DOUBLE_EQ(c.z(), 2.0);
}

TEST(Glb, ReadBackMatchesTheCloudAndCameras) {
  r3::test::ScratchDir tmp("r3_scene_");
  Scene s = make_scene(4);
  // An unregistered image has no frustum.
  SceneCamera failed = s.cameras[3];
  failed.name = "failed.jpg";
  failed.registered = false;
  failed.status = "PnP: too few inliers";
  s.cameras.push_back(failed);
  write_glb(tmp / "scene.glb", s.cloud, s.cameras, frustum_depth(s.cameras, s.cloud));
  std::vector<RegisteredImage> expected;
  for (size_t i = 0; i < 4; ++i) {
    expected.push_back(s.images[i]);
    expected.back().name = s.cameras[i].name;  // camera nodes are named by the input image
  }
  r3::test::expect_glb_matches(tmp / "scene.glb", s.cloud, expected);
  // Depth and parent ride along as extras; depths get their own colours.
  const auto model = r3::test::load_glb(tmp / "scene.glb");
  for (const auto& n : model.nodes)
    if (n.name == "input_2.jpg") {
      EXPECT_EQ(n.extras.Get("depth").GetNumberAsInt(), 2);
      EXPECT_EQ(n.extras.Get("parent").Get<std::string>(), "input_1.jpg");
    }
  EXPECT_NE(depth_colour(0, 3), depth_colour(3, 3));
  r3::test::expect_gltf_valid(tmp / "scene.glb");
  // An empty cloud and no cameras still make a valid file.
  write_glb(tmp / "empty.glb", PointCloud{}, {}, 0.1);
  r3::test::expect_glb_matches(tmp / "empty.glb", PointCloud{}, {});
  r3::test::expect_gltf_valid(tmp / "empty.glb");
  EXPECT_THROW(write_glb(tmp / "no_such_dir/x.glb", s.cloud, s.cameras, 0.1), Error);
}

TEST(TransformsJson, ReadBackMatchesTheCameras) {
  r3::test::ScratchDir tmp("r3_scene_");
  const Scene s = make_scene(3);
  write_transforms_json(tmp / "transforms.json", s.images, "images", "points.ply");
  r3::test::expect_transforms_match(tmp / "transforms.json", s.images, "points.ply");
  {
    std::ifstream f(tmp / "transforms.json");
    const auto j = nlohmann::json::parse(f);
    EXPECT_TRUE(j.contains("fl_x")) << "shared intrinsics belong at the top";
    EXPECT_FALSE(j.at("frames").at(0).contains("fl_x"));
  }
  // Different intrinsics go per frame; no cloud: no ply_file_path.
  std::vector<RegisteredImage> mixed = s.images;
  mixed[1].camera.fx = 41.0;
  mixed[1].camera.width = 40;
  write_transforms_json(tmp / "mixed.json", mixed, "images", "");
  r3::test::expect_transforms_match(tmp / "mixed.json", mixed, "");
  std::ifstream f(tmp / "mixed.json");
  const auto j = nlohmann::json::parse(f);
  EXPECT_FALSE(j.contains("fl_x"));
  EXPECT_EQ(j.at("frames").at(1).at("fl_x").get<double>(), 41.0);
  EXPECT_THROW(write_transforms_json(tmp / "no_such_dir/t.json", s.images, "images", ""), Error);
}

TEST(Viewer, InlinesThreeJsAndTheScene) {
  r3::test::ScratchDir tmp("r3_scene_");
  Scene s = make_scene(3);
  s.cameras[0].name = "a</script>b.jpg";  // names are data, never markup
  const std::string three = default_three_js_dir();
  if (!missing_three_js_file(three).empty()) {
    if (r3::test::in_ci()) FAIL() << "three.js missing under CI: " << missing_three_js_file(three);
    GTEST_SKIP() << missing_three_js_file(three) << " missing (Debian package libjs-three)";
  }
  write_viewer_html(tmp / "viewer.html", s.cloud, s.cloud.size() * 2, s.cameras, 0.1, three);
  std::ifstream f(tmp / "viewer.html");
  const std::string page((std::istreambuf_iterator<char>(f)), {});
  EXPECT_EQ(page.find("/*R3:"), std::string::npos) << "a placeholder was left";
  EXPECT_NE(page.find("OrbitControls"), std::string::npos);
  EXPECT_NE(page.find("REVISION"), std::string::npos) << "three.min.js not inlined";
  EXPECT_NE(page.find("\"input_2.jpg\""), std::string::npos);
  EXPECT_NE(page.find("\"images/view_1.png\""), std::string::npos);
  EXPECT_EQ(page.find("<script src"), std::string::npos) << "the page must not load scripts from elsewhere";
  // Only the page's own </script> tags close script elements.
  size_t closes = 0;
  for (size_t p = page.find("</script"); p != std::string::npos; p = page.find("</script", p + 1)) ++closes;
  EXPECT_EQ(closes, 4u);
  // A missing three.js is an error naming the file.
  try {
    write_viewer_html(tmp / "v2.html", s.cloud, s.cloud.size(), s.cameras, 0.1, tmp / "no_three");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no_three/three.min.js"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("libjs-three"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(tmp / "v2.html"));
}

}  // namespace
}  // namespace r3
