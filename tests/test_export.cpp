// Exports: PLY, COLMAP (text + binary, read back, checked by `colmap model_analyzer`
// when installed), images/ folder, cameras.json.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <iostream>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "pipeline/evaluation/colmap_reader.h"
#include "pipeline/evaluation/pose_metrics.h"
#include "pipeline/evaluation/synthetic_scene.h"
#include "pipeline/export/export_cameras_json.h"
#include "pipeline/export/export_colmap.h"
#include "pipeline/export/export_ply.h"
#include "pipeline/geometry/point_cloud.h"
#include "tests/support/golden.h"
#include "tests/support/scratch_dir.h"

namespace r3 {
namespace {

namespace fs = std::filesystem;


struct Scene {
  std::vector<SyntheticView> views;
  std::vector<std::vector<float>> confs;
  std::vector<RegisteredImage> images;
  std::vector<PointmapView> pointmaps() const {
    std::vector<PointmapView> out;
    for (size_t i = 0; i < views.size(); ++i) out.push_back(views[i].view(confs[i]));
    return out;
  }
};

Scene make_scene(int n = 3, int W = 40, int H = 30) {
  Scene s;
  const SyntheticScene scene = SyntheticScene::make_default();
  const auto poses = synthetic_camera_ring(n, 1.6, 0.0, Eigen::Vector3d::Zero());
  for (int i = 0; i < n; ++i) {
    const PinholeCamera cam = PinholeCamera::from_focal(W, H, 36.0);
    s.views.push_back(render_synthetic_view(scene, cam, poses[size_t(i)]));
    std::vector<float> conf(size_t(W) * H);
    for (size_t p = 0; p < conf.size(); ++p) conf[p] = 1.0f + float((p * 7 + size_t(i) * 3) % 10);  // 1..10
    s.confs.push_back(conf);
    RegisteredImage im;
    im.name = "view_" + std::to_string(i) + ".png";
    im.camera = cam;
    im.cam_from_world = s.views.back().cam_from_world();
    im.to_original = PixelToOriginal::from_resize_crop(4 * W + 3, 4 * H + 5, W + 8, H, 4, 0);
    s.images.push_back(im);
  }
  return s;
}

// ---------------- point cloud / PLY ----------------

TEST(PointCloud, ConfidenceFilterMatchesNaiveCount) {
  const Scene s = make_scene();
  const auto pm = s.pointmaps();
  PointCloudOptions opts;
  opts.min_conf = 6.0;
  const PointCloud cloud = gather_point_cloud(pm, opts);
  size_t naive = 0;
  for (const auto& c : s.confs)
    for (float v : c) naive += v > 6.0f;
  ASSERT_EQ(cloud.size(), naive);
  for (size_t k = 0; k < cloud.size(); ++k) {
    const int v = cloud.image_index[k], p = cloud.pixel_index[k];
    ASSERT_GT(s.confs[size_t(v)][size_t(p)], 6.0f);
    ASSERT_EQ(cloud.xyz[k].x(), s.views[size_t(v)].xyz_world[size_t(p) * 3]);
    ASSERT_EQ(cloud.rgb[k][2], s.views[size_t(v)].rgb[size_t(p) * 3 + 2]);
  }
  // Default threshold (ln 3) keeps conf >= 2 here.
  EXPECT_GT(gather_point_cloud(pm).size(), naive);
  std::vector<float> short_conf(5);
  PointmapView bad = pm[0];
  bad.conf = short_conf;
  EXPECT_THROW(gather_point_cloud(std::vector<PointmapView>{bad}), Error);
}

TEST(PointCloud, SubsampleIsDeterministicUniformSubset) {
  const Scene s = make_scene();
  const auto pm = s.pointmaps();
  PointCloudOptions all;
  all.min_conf = 0;
  const PointCloud full = gather_point_cloud(pm, all);
  PointCloudOptions sub = all;
  sub.max_points = 500;
  sub.seed = 42;
  const PointCloud a = gather_point_cloud(pm, sub), b = gather_point_cloud(pm, sub);
  ASSERT_EQ(a.size(), 500u);
  EXPECT_EQ(a.pixel_index, b.pixel_index);
  sub.seed = 43;
  EXPECT_NE(gather_point_cloud(pm, sub).pixel_index, a.pixel_index);
  // Subset of the full cloud, in gather order.
  std::map<std::pair<int, int>, size_t> pos;
  for (size_t k = 0; k < full.size(); ++k) pos[{full.image_index[k], full.pixel_index[k]}] = k;
  size_t last = 0;
  for (size_t k = 0; k < a.size(); ++k) {
    auto it = pos.find({a.image_index[k], a.pixel_index[k]});
    ASSERT_NE(it, pos.end());
    if (k) {
      ASSERT_GT(it->second, last);
    }
    last = it->second;
  }
  // Uniformity: every index of 10 is chosen about half of the time for k = 5.
  std::vector<int> hits(10, 0);
  for (uint64_t seed = 0; seed < 4000; ++seed)
    for (size_t i : random_subset_sorted(10, 5, seed)) ++hits[i];
  for (int h : hits) EXPECT_NEAR(h / 4000.0, 0.5, 0.04);
}

TEST(Ply, RoundTrip) {
  r3::test::ScratchDir tmp("r3_export_");
  const Scene s = make_scene();
  PointCloudOptions opts;
  opts.min_conf = 3.0;
  const PointCloud cloud = gather_point_cloud(s.pointmaps(), opts);
  for (bool with_conf : {false, true}) {
    const std::string path = tmp / (with_conf ? "c.ply" : "p.ply");
    write_ply(path, cloud, with_conf);
    const PointCloud back = read_ply(path);
    ASSERT_EQ(back.size(), cloud.size());
    EXPECT_EQ(back.xyz, cloud.xyz);
    EXPECT_EQ(back.rgb, cloud.rgb);
    if (with_conf) {
      EXPECT_EQ(back.conf, cloud.conf);
    } else {
      EXPECT_TRUE(back.conf.empty());
    }
    // Header + packed little-endian records.
    std::ifstream f(path, std::ios::binary);
    std::string content((std::istreambuf_iterator<char>(f)), {});
    const size_t header_end = content.find("end_header\n") + 11;
    EXPECT_NE(content.find("format binary_little_endian 1.0"), std::string::npos);
    EXPECT_EQ(content.size() - header_end, cloud.size() * (with_conf ? 19 : 15));
    float x0;
    std::memcpy(&x0, content.data() + header_end, 4);
    EXPECT_EQ(x0, cloud.xyz[0].x());
  }
  // Truncated and ASCII files are rejected with an error.
  {
    std::ifstream f(tmp / "p.ply", std::ios::binary);
    std::string content((std::istreambuf_iterator<char>(f)), {});
    std::ofstream(tmp / "trunc.ply", std::ios::binary) << content.substr(0, content.size() - 7);
    EXPECT_THROW(read_ply(tmp / "trunc.ply"), Error);
    std::ofstream(tmp / "ascii.ply") << "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                                        "property float z\nend_header\n0 0 0\n";
    EXPECT_THROW(read_ply(tmp / "ascii.ply"), Error);
    std::ofstream(tmp / "huge.ply", std::ios::binary)
        << "ply\nformat binary_little_endian 1.0\nelement vertex 999999999999\nproperty float x\n"
           "property float y\nproperty float z\nend_header\n";
    EXPECT_THROW(read_ply(tmp / "huge.ply"), Error);
  }
  EXPECT_THROW(write_ply(tmp / "no_such_dir/x.ply", cloud), Error);
}

// Reference scans (DTU STL, laser scans) come with double coordinates, normals
// and a face element after the vertices: read as float, the rest skipped.
TEST(Ply, DoubleCoordinatesAndExtraPropertiesOfReferenceScans) {
  r3::test::ScratchDir tmp("r3_export_");
  const double xyz[3][3] = {{1.25, -2.5, 1e3 + 0.125}, {0.1, 0.2, 0.3}, {-7, 8, 9.5}};
  std::ofstream f(tmp / "scan.ply", std::ios::binary);
  f << "ply\nformat binary_little_endian 1.0\ncomment scan\nelement vertex 3\nproperty double x\nproperty double y\n"
       "property double z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty uchar red\n"
       "property uchar green\nproperty uchar blue\nproperty uchar alpha\nelement face 0\n"
       "property list uchar int vertex_indices\nend_header\n";
  for (const auto& p : xyz) {
    f.write(reinterpret_cast<const char*>(p), 24);
    const float n[3] = {0, 0, 1};
    f.write(reinterpret_cast<const char*>(n), 12);
    const uint8_t c[4] = {10, 20, 30, 255};
    f.write(reinterpret_cast<const char*>(c), 4);
  }
  f.close();
  const PointCloud back = read_ply(tmp / "scan.ply");
  ASSERT_EQ(back.size(), 3u);
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k) EXPECT_EQ(back.xyz[size_t(i)][k], float(xyz[i][k]));
  EXPECT_EQ(back.rgb[2], (std::array<uint8_t, 3>{10, 20, 30}));
}

// ---------------- COLMAP ----------------

void expect_models_equal(const ColmapModel& a, const ColmapModel& b) {
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (const auto& [id, c] : a.cameras) {
    const ColmapCamera& d = b.cameras.at(id);
    EXPECT_EQ(c.model, d.model);
    EXPECT_EQ(c.width, d.width);
    EXPECT_EQ(c.height, d.height);
    EXPECT_EQ(c.params, d.params);
  }
  ASSERT_EQ(a.images.size(), b.images.size());
  for (const auto& [id, im] : a.images) {
    const ColmapImage& jm = b.images.at(id);
    EXPECT_EQ(im.name, jm.name);
    EXPECT_EQ(im.camera_id, jm.camera_id);
    EXPECT_EQ(im.qvec, jm.qvec);
    EXPECT_EQ(im.tvec, jm.tvec);
    EXPECT_EQ(im.points2D_xy, jm.points2D_xy);
    EXPECT_EQ(im.points2D_point3D_id, jm.points2D_point3D_id);
  }
  ASSERT_EQ(a.points3D.size(), b.points3D.size());
  for (const auto& [id, p] : a.points3D) {
    const ColmapPoint3D& q = b.points3D.at(id);
    ASSERT_EQ(p.xyz, q.xyz);
    ASSERT_EQ(p.rgb, q.rgb);
    ASSERT_EQ(p.error, q.error);
    ASSERT_EQ(p.track.size(), q.track.size());
    for (size_t k = 0; k < p.track.size(); ++k) {
      ASSERT_EQ(p.track[k].image_id, q.track[k].image_id);
      ASSERT_EQ(p.track[k].point2D_idx, q.track[k].point2D_idx);
    }
  }
}

TEST(Colmap, BuildModelIsConsistent) {
  const Scene s = make_scene();
  PointCloudOptions opts;
  opts.min_conf = 6.0;
  const PointCloud cloud = gather_point_cloud(s.pointmaps(), opts);
  const ColmapModel model = build_colmap_model(s.images, cloud);
  ASSERT_EQ(model.images.size(), s.images.size());
  ASSERT_EQ(model.points3D.size(), cloud.size());
  for (size_t i = 0; i < s.images.size(); ++i) {
    const ColmapImage& im = model.images.at(uint32_t(i + 1));
    const ColmapCamera& cam = model.cameras.at(im.camera_id);
    EXPECT_EQ(im.name, s.images[i].name);
    EXPECT_EQ(cam.model, "PINHOLE");
    EXPECT_EQ(cam.width, uint64_t(s.images[i].camera.width));
    EXPECT_EQ(cam.params[2], s.images[i].camera.cx + 0.5);  // COLMAP pixel centres at +0.5
    EXPECT_EQ(cam.params[3], s.images[i].camera.cy + 0.5);
    // qvec (w, x, y, z) is the cam_from_world rotation.
    const Eigen::Quaterniond q(im.qvec[0], im.qvec[1], im.qvec[2], im.qvec[3]);
    EXPECT_LT((q.toRotationMatrix() - s.images[i].cam_from_world.rotation).norm(), 1e-12);
    EXPECT_EQ(im.tvec, s.images[i].cam_from_world.translation);
  }
  // Each point: one observation in its own image, at its pixel centre, and it
  // reprojects there with the COLMAP camera (exact synthetic data).
  double max_reproj = 0;
  for (const auto& [id, pt] : model.points3D) {
    ASSERT_EQ(pt.track.size(), 1u);
    const ColmapImage& im = model.images.at(pt.track[0].image_id);
    const ColmapCamera& cam = model.cameras.at(im.camera_id);
    ASSERT_LT(pt.track[0].point2D_idx, im.points2D_xy.size());
    EXPECT_EQ(im.points2D_point3D_id[pt.track[0].point2D_idx], id);
    const Eigen::Vector2d xy = im.points2D_xy[pt.track[0].point2D_idx];
    const Eigen::Quaterniond q(im.qvec[0], im.qvec[1], im.qvec[2], im.qvec[3]);
    const Eigen::Vector3d pc = q.toRotationMatrix() * pt.xyz + im.tvec;
    const Eigen::Vector2d uv(cam.params[0] * pc.x() / pc.z() + cam.params[2], cam.params[1] * pc.y() / pc.z() + cam.params[3]);
    max_reproj = std::max(max_reproj, (uv - xy).norm());
    EXPECT_LT(pt.error, 1e-3);
    const size_t k = size_t(id - 1);
    EXPECT_EQ(xy.x(), cloud.pixel_index[k] % s.images[0].camera.width + 0.5);
  }
  EXPECT_LT(max_reproj, 1e-3);
  // Bad inputs.
  auto bad_images = s.images;
  bad_images[1].name = "has space.png";
  EXPECT_THROW(build_colmap_model(bad_images, cloud), Error);
  EXPECT_EQ(colmap_safe_name("a b/c.png"), "a_b_c.png");
  PointCloud bad_cloud = cloud;
  bad_cloud.image_index[0] = 7;
  EXPECT_THROW(build_colmap_model(s.images, bad_cloud), Error);
}

TEST(Colmap, TextAndBinaryRoundTrip) {
  r3::test::ScratchDir tmp("r3_export_");
  const Scene s = make_scene();
  PointCloudOptions opts;
  opts.min_conf = 4.0;
  ColmapModel model = build_colmap_model(s.images, gather_point_cloud(s.pointmaps(), opts));
  // An unobserved 2D point and an awkward double, to exercise the formats.
  model.images.at(1).points2D_xy.emplace_back(0.1, 1.0 / 3.0);
  model.images.at(1).points2D_point3D_id.push_back(kColmapInvalidPoint3DId);
  write_colmap_text(model, tmp / "text");
  write_colmap_binary(model, tmp / "bin");
  expect_models_equal(model, read_colmap_text(tmp / "text"));
  expect_models_equal(model, read_colmap_binary(tmp / "bin"));
  expect_models_equal(model, read_colmap(tmp / "bin"));
  expect_models_equal(model, read_colmap(tmp / "text"));
}

TEST(Colmap, CorruptBinaryIsAnError) {
  r3::test::ScratchDir tmp("r3_export_");
  const Scene s = make_scene(2, 16, 12);
  const ColmapModel model = build_colmap_model(s.images, gather_point_cloud(s.pointmaps()));
  write_colmap_binary(model, tmp / "bin");
  std::ifstream f(tmp / "bin/points3D.bin", std::ios::binary);
  std::string content((std::istreambuf_iterator<char>(f)), {});
  f.close();
  std::ofstream(tmp / "bin/points3D.bin", std::ios::binary | std::ios::trunc) << content.substr(0, content.size() - 3);
  EXPECT_THROW(read_colmap_binary(tmp / "bin"), Error);
  // A huge count is refused before allocating.
  std::string huge = content;
  const uint64_t n = 1ull << 60;
  std::memcpy(huge.data(), &n, 8);
  std::ofstream(tmp / "bin/points3D.bin", std::ios::binary | std::ios::trunc) << huge;
  EXPECT_THROW(read_colmap_binary(tmp / "bin"), Error);
  // Text with a wrong parameter count.
  fs::create_directories(tmp / "text");
  std::ofstream(tmp / "text/cameras.txt") << "1 PINHOLE 10 10 5 5 5\n";
  std::ofstream(tmp / "text/images.txt") << "";
  std::ofstream(tmp / "text/points3D.txt") << "";
  EXPECT_THROW(read_colmap_text(tmp / "text"), Error);
  EXPECT_THROW(read_colmap_text(tmp / "missing"), Error);
}

TEST(Colmap, ImageFolderRoundTrip) {
  r3::test::ScratchDir tmp("r3_export_");
  const Scene s = make_scene(2);
  write_image_folder(tmp / "images", s.images, s.pointmaps());
  for (size_t i = 0; i < s.images.size(); ++i) {
    const cv::Mat bgr = cv::imread(tmp / ("images/" + s.images[i].name), cv::IMREAD_COLOR);
    ASSERT_FALSE(bgr.empty());
    ASSERT_EQ(bgr.cols, s.images[i].camera.width);
    ASSERT_EQ(bgr.rows, s.images[i].camera.height);
    for (int y = 0; y < bgr.rows; ++y)
      for (int x = 0; x < bgr.cols; ++x) {
        const auto px = bgr.at<cv::Vec3b>(y, x);
        const size_t p = (size_t(y) * bgr.cols + x) * 3;
        ASSERT_EQ(px[2], s.views[i].rgb[p]);      // R
        ASSERT_EQ(px[1], s.views[i].rgb[p + 1]);  // G
        ASSERT_EQ(px[0], s.views[i].rgb[p + 2]);  // B
      }
  }
  auto bad = s.images;
  bad[0].name = "../escape.png";
  EXPECT_THROW(write_image_folder(tmp / "images", bad, s.pointmaps()), Error);
}

std::string run_capture(const std::string& cmd, int* status) {
  std::string out;
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!p) {
    *status = -1;
    return out;
  }
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  *status = ::pclose(p);
  return out;
}

// The exported model is accepted by COLMAP itself (Debian package `colmap`).
TEST(Colmap, ModelAnalyzerAcceptsExport) {
  int status = 0;
  run_capture("command -v colmap", &status);
  if (status != 0) {
    if (test::in_ci()) FAIL() << "colmap is not installed (apt-get install colmap) but CI=true";
    GTEST_SKIP() << "colmap binary not found; install the Debian package `colmap` to run this check";
  }
  r3::test::ScratchDir tmp("r3_export_");
  const Scene s = make_scene(4);
  PointCloudOptions opts;
  opts.min_conf = 6.0;
  const PointCloud cloud = gather_point_cloud(s.pointmaps(), opts);
  const ColmapModel model = build_colmap_model(s.images, cloud);
  write_colmap_binary(model, tmp / "bin");
  write_colmap_text(model, tmp / "text");
  for (const char* sub : {"bin", "text"}) {
    const std::string out =
        run_capture("QT_QPA_PLATFORM=offscreen colmap model_analyzer --path '" + (tmp / sub) + "'", &status);
    ASSERT_EQ(status, 0) << out;
    std::cout << "colmap model_analyzer (" << sub << "):\n" << out;
    std::smatch m;
    ASSERT_TRUE(std::regex_search(out, m, std::regex("Registered images: (\\d+)"))) << out;
    EXPECT_EQ(std::stoul(m[1]), s.images.size()) << out;
    ASSERT_TRUE(std::regex_search(out, m, std::regex("Points: (\\d+)"))) << out;
    EXPECT_EQ(std::stoul(m[1]), cloud.size()) << out;
    ASSERT_TRUE(std::regex_search(out, m, std::regex("Mean reprojection error: ([0-9.eE+-]+)"))) << out;
    EXPECT_LT(std::stod(m[1]), 1e-2) << out;
  }
  // COLMAP reads our binary and writes its own text; ours reads that back equal.
  fs::create_directories(tmp / "converted");
  const std::string out = run_capture("QT_QPA_PLATFORM=offscreen colmap model_converter --input_path '" + (tmp / "bin") +
                                          "' --output_path '" + (tmp / "converted") + "' --output_type TXT",
                                      &status);
  ASSERT_EQ(status, 0) << out;
  const ColmapModel conv = read_colmap_text(tmp / "converted");
  ASSERT_EQ(conv.images.size(), model.images.size());
  ASSERT_EQ(conv.points3D.size(), model.points3D.size());
  for (const auto& [id, im] : model.images) {
    const ColmapImage& c = conv.images.at(id);
    EXPECT_EQ(c.name, im.name);
    EXPECT_LT((c.qvec - im.qvec).norm(), 1e-12);
    EXPECT_LT((c.tvec - im.tvec).norm(), 1e-12);
    ASSERT_EQ(c.points2D_xy.size(), im.points2D_xy.size());
    EXPECT_EQ(c.points2D_point3D_id, im.points2D_point3D_id);
    const ColmapCamera &cc = conv.cameras.at(c.camera_id), &mc = model.cameras.at(im.camera_id);
    EXPECT_EQ(cc.model, mc.model);
    for (size_t k = 0; k < mc.params.size(); ++k) EXPECT_NEAR(cc.params[k], mc.params[k], 1e-9);
  }
  for (const auto& [id, pt] : model.points3D) {
    const ColmapPoint3D& c = conv.points3D.at(id);
    ASSERT_LT((c.xyz - pt.xyz).norm(), 1e-9);
    ASSERT_EQ(c.rgb, pt.rgb);
    ASSERT_EQ(c.track.size(), 1u);
    ASSERT_EQ(c.track[0].image_id, pt.track[0].image_id);
    ASSERT_EQ(c.track[0].point2D_idx, pt.track[0].point2D_idx);
  }
}

// ---------------- cameras.json ----------------

TEST(CamerasJson, RoundTripAndPixelMapping) {
  r3::test::ScratchDir tmp("r3_export_");
  const Scene s = make_scene(3);
  write_cameras_json(tmp / "cameras.json", s.images);
  const auto back = read_cameras_json(tmp / "cameras.json");
  ASSERT_EQ(back.size(), s.images.size());
  for (size_t i = 0; i < back.size(); ++i) {
    const RegisteredImage &a = s.images[i], &b = back[i];
    EXPECT_EQ(a.name, b.name);
    EXPECT_EQ(a.camera.width, b.camera.width);
    EXPECT_EQ(a.camera.height, b.camera.height);
    EXPECT_EQ(a.camera.fx, b.camera.fx);
    EXPECT_EQ(a.camera.cy, b.camera.cy);
    EXPECT_LT((a.cam_from_world.matrix() - b.cam_from_world.matrix()).norm(), 1e-12);
    EXPECT_EQ(a.to_original.orig_width, b.to_original.orig_width);
    EXPECT_EQ(a.to_original.scale_x, b.to_original.scale_x);
    EXPECT_EQ(a.to_original.offset_x, b.to_original.offset_x);
    EXPECT_EQ(a.to_original.offset_y, b.to_original.offset_y);
  }
  // The stored matrix is world_from_cam: its translation is the camera centre.
  std::ifstream f(tmp / "cameras.json");
  const nlohmann::json j = nlohmann::json::parse(f);
  const auto& m = j.at("images").at(1).at("world_from_cam");
  const Eigen::Vector3d c = camera_center(s.images[1].cam_from_world);
  EXPECT_NEAR(m[0][3].get<double>(), c.x(), 1e-12);
  EXPECT_NEAR(m[2][3].get<double>(), c.z(), 1e-12);
  EXPECT_EQ(m[3][3].get<double>(), 1.0);
  // Resize 1003x755 -> 256x193 (ratio ~0.255), crop 8 px left / 0 top to 240x192:
  // processed corners map back to the original crop window.
  const PixelToOriginal p = PixelToOriginal::from_resize_crop(1003, 755, 256, 193, 8, 0);
  EXPECT_NEAR(p.to_original({0, 0}).x(), 8 * 1003.0 / 256, 1e-12);
  EXPECT_NEAR(p.to_original({240, 192}).x(), 248 * 1003.0 / 256, 1e-12);
  EXPECT_NEAR(p.to_original({240, 192}).y(), 192 * 755.0 / 193, 1e-12);
  EXPECT_NEAR(p.to_original({256 - 8, 193}).x(), 1003.0, 1e-9);  // right edge of the resized image
  // Errors name the file.
  std::ofstream(tmp / "bad.json") << "{\"images\": [{\"name\": \"x\"}]}";
  try {
    read_cameras_json(tmp / "bad.json");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.json"), std::string::npos);
  }
}

}  // namespace
}  // namespace r3
