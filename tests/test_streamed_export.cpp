// The streamed output writer (write_reconstruction, one image's points at a
// time) against the reference that gathers everything in memory first, as the
// writer did before (tests/support/reference_export.h): every file of the
// output folder byte for byte, on synthetic reconstructions with odd image
// sizes, points below the threshold and non-finite ones, PnP failures,
// max_points set and unset, a viewer subset smaller and larger than the cloud.
// And a full disk (RLIMIT_FSIZE) in the middle of each large file: a clear
// r3::Error naming the file, nothing left behind.
#include <gtest/gtest.h>

#include <sys/resource.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <tuple>

#include "core/error.h"
#include "pipeline/exported_points.h"
#include "pipeline/reconstruction_output.h"
#include "tests/support/reference_export.h"
#include "tests/support/scratch_dir.h"

namespace fs = std::filesystem;

namespace r3 {
namespace {

// n images of W x H: random points (some non-finite), raw confidences spread
// around the threshold 6, random colours, a tree over them, PnP failing for
// the images in `failed`, cameras scattered around the points.
Reconstruction synthetic_reconstruction(int n, int W, int H, const std::set<int>& failed, uint64_t seed,
                                       float min_conf = 1) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(-1, 1), c(min_conf, 11);
  Reconstruction rec;
  std::vector<int> parent(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    PreprocessedImage im;
    im.name = "photo " + std::to_string(i % 3) + ".jpg";  // repeated and unsafe: output names are made unique
    im.width = W;
    im.height = H;
    im.rgb = cv::Mat(H, W, CV_8UC3);
    for (size_t b = 0; b < size_t(W * H * 3); ++b) im.rgb.data[b] = uint8_t(rng() & 0xff);
    im.to_original = PixelMapping{2 * W + 1, 2 * H + 3, 2 * W, 2 * H, 3, 5, W, H, W, H};
    rec.images.push_back(im);
    std::vector<float> pts(size_t(W * H * 3)), conf(size_t(W * H));
    for (auto& v : pts) v = u(rng) * 3.f + float(i);
    for (auto& v : conf) v = c(rng);
    for (size_t p = 0; p < conf.size(); p += 17) pts[p * 3 + (p % 3)] = p % 2 ? NAN : INFINITY;
    rec.pts3d.push_back(pts);
    rec.conf.push_back(conf);
    parent[size_t(i)] = i == 0 ? -1 : int(rng() % uint64_t(i));
    PnpResult pose;
    pose.ok = !failed.count(i);
    if (pose.ok) {
      pose.cam_from_world.rotation =
          Eigen::AngleAxisd(0.3 * i, Eigen::Vector3d(1, 2, 0.5 * i).normalized()).toRotationMatrix();
      pose.cam_from_world.translation = Eigen::Vector3d(0.1 * i, -0.2, 4 + 0.3 * i);
      pose.world_from_cam = pose.cam_from_world.inverse();
    } else {
      pose.reason = "too few inliers";
    }
    rec.poses.push_back(pose);
  }
  rec.tree = tree_from_parents(parent);
  rec.focal_px = 0.9 * W + 0.37;
  return rec;
}

// Every file under `dir`: relative path -> bytes (folders, empty ones too: "path/" -> "").
std::map<std::string, std::string> read_tree(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_directory()) files[fs::relative(e.path(), dir).string() + "/"] = "";
    if (!e.is_regular_file()) continue;
    std::ifstream in(e.path(), std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    files[fs::relative(e.path(), dir).string()] = s.str();
  }
  return files;
}

// A stand-in for libjs-three: small scripts, one with "</" for the page's escaping.
std::string fake_three_js(const test::ScratchDir& tmp) {
  const fs::path dir = tmp.path() / "three";
  fs::create_directories(dir / "examples/js/controls");
  std::ofstream(dir / "three.min.js") << "var THREE = {}; // </script> must not close the page\n";
  std::ofstream(dir / "examples/js/controls/OrbitControls.js") << "THREE.OrbitControls = function () {};\n";
  return dir.string();
}

struct Case {
  const char* name;
  int n, W, H;
  std::set<int> failed;
  size_t max_points, viewer_max_points;
  const char* exports;
  bool subsampled;  // max_points is below the cloud's size (checked, so that the case tests what it says)
};

void PrintTo(const Case& c, std::ostream* os) { *os << c.name; }

class StreamedExport : public ::testing::TestWithParam<Case> {};

TEST_P(StreamedExport, WritesTheSameBytesAsTheInMemoryWriter) {
  const Case& c = GetParam();
  test::ScratchDir tmp("r3_streamed_export_");
  const Reconstruction rec = synthetic_reconstruction(c.n, c.W, c.H, c.failed, 7 + uint64_t(c.n));
  OutputOptions opt;
  opt.max_points = c.max_points;
  opt.viewer_max_points = c.viewer_max_points;
  opt.exports = parse_output_formats(c.exports);
  opt.three_js_dir = fake_three_js(tmp);
  opt.settings = {{"size", "224"}, {"note", "a \"quoted\" </setting>"}};
  PointCloudOptions po;
  po.min_conf = opt.min_conf;
  po.max_points = opt.max_points;
  std::vector<size_t> every_image;
  for (size_t i = 0; i < rec.images.size(); ++i) every_image.push_back(i);
  EXPECT_EQ(count_exported_points(rec, every_image, po).subsampled, c.subsampled);
  reference::old_write_reconstruction(rec, tmp / "reference", opt);
  write_reconstruction(rec, tmp / "streamed", opt);
  const auto expected = read_tree(tmp / "reference"), got = read_tree(tmp / "streamed");
  std::vector<std::string> expected_names, got_names;
  for (const auto& [name, bytes] : expected) expected_names.push_back(name);
  for (const auto& [name, bytes] : got) got_names.push_back(name);
  ASSERT_EQ(got_names, expected_names);
  for (const auto& [name, bytes] : expected) {
    const std::string& g = got.at(name);
    EXPECT_EQ(g.size(), bytes.size()) << name;
    EXPECT_TRUE(g == bytes) << name << " differs from the in-memory writer's";
  }
  EXPECT_FALSE(fs::exists(tmp / "streamed.partial"));
}

INSTANTIATE_TEST_SUITE_P(
    Reconstructions, StreamedExport,
    ::testing::Values(
        // All points (~half pass the threshold), the viewer shows a subset.
        Case{"all_points_viewer_subset", 6, 37, 23, {2}, 0, 1000, "all", false},
        // max_points subsamples; the viewer's subset is drawn from the subsample.
        Case{"max_points_viewer_subset", 7, 31, 19, {0, 4}, 1500, 700, "all", true},
        // max_points larger than the cloud; the viewer shows everything.
        Case{"max_points_unused", 5, 29, 17, {}, 1000000, 200000, "all", false},
        // One registered camera: the frusta are sized from the cloud's bounds.
        Case{"one_registered", 4, 23, 13, {0, 1, 3}, 401, 333, "all", true},
        // No registered camera: no COLMAP model, no images.
        Case{"none_registered", 3, 19, 11, {0, 1, 2}, 0, 100, "ply,glb,viewer,json,transforms", false},
        // Export lists that leave the cloud or the images out.
        // COLMAP subsamples the registered images' points alone.
        Case{"colmap_only", 5, 27, 15, {3}, 500, 100, "colmap", true},
        Case{"cameras_only", 4, 21, 9, {1}, 0, 100, "json,transforms", false}),
    [](const ::testing::TestParamInfo<Case>& info) { return std::string(info.param.name); });

// The walk hands over exactly gather_point_cloud's points, in its order.
TEST(ExportedPoints, WalksTheGatheredCloud) {
  const Reconstruction rec = synthetic_reconstruction(6, 33, 21, {}, 11);
  for (size_t max_points : {size_t(0), size_t(777), size_t(5000), size_t(100000)}) {
    PointCloudOptions po;
    po.min_conf = 6;
    po.max_points = max_points;
    std::vector<PointmapView> views;
    for (size_t i = 0; i < rec.images.size(); ++i) views.push_back(pointmap_view(rec, i, true));
    const PointCloud cloud = gather_point_cloud(views, po);
    const ExportedPoints e = count_exported_points(rec, {0, 1, 2, 3, 4, 5}, po);
    ASSERT_EQ(e.total, cloud.size()) << max_points;
    EXPECT_EQ(e.bounds.lo, bounds_of(cloud).lo);
    EXPECT_EQ(e.bounds.hi, bounds_of(cloud).hi);
    size_t at = 0;
    for_each_exported_image(rec, e, true, [&](size_t k, size_t first, const PointCloud& points, const PointmapView&) {
      EXPECT_EQ(first, at);
      EXPECT_EQ(points.size(), e.kept[k]);
      for (size_t p = 0; p < points.size(); ++p, ++at) {
        ASSERT_EQ(points.xyz[p], cloud.xyz[at]);
        ASSERT_EQ(points.rgb[p], cloud.rgb[at]);
        ASSERT_EQ(points.conf[p], cloud.conf[at]);
        ASSERT_EQ(points.image_index[p], cloud.image_index[at]);
        ASSERT_EQ(points.pixel_index[p], cloud.pixel_index[at]);
      }
    });
    EXPECT_EQ(at, cloud.size());
  }
}

// A file-size limit makes every write past it fail (EFBIG), as a full disk
// would: each of the large files in turn fails part-way.
class FileSizeLimit {
 public:
  explicit FileSizeLimit(rlim_t bytes) {
    getrlimit(RLIMIT_FSIZE, &saved_);
    old_handler_ = std::signal(SIGXFSZ, SIG_IGN);
    rlimit l = saved_;
    l.rlim_cur = bytes;
    setrlimit(RLIMIT_FSIZE, &l);
  }
  ~FileSizeLimit() {
    setrlimit(RLIMIT_FSIZE, &saved_);
    std::signal(SIGXFSZ, old_handler_);
  }

 private:
  rlimit saved_{};
  void (*old_handler_)(int) = nullptr;
};

TEST(StreamedExportErrors, AFullDiskNamesTheFileAndLeavesNothing) {
  test::ScratchDir tmp("r3_streamed_export_");
  // Every point above the threshold: the point files outgrow scene.safetensors,
  // so that limits between their sizes make each of them fail in turn.
  const Reconstruction rec = synthetic_reconstruction(5, 41, 27, {1}, 3, /*min_conf=*/7);
  OutputOptions opt;
  opt.three_js_dir = fake_three_js(tmp);
  write_reconstruction(rec, tmp / "complete", opt);
  const auto files = read_tree(tmp / "complete");
  std::set<std::string> named;
  for (const auto& [name, bytes] : files) {
    if (bytes.size() < 8192) continue;  // the small files: one write each
    const size_t limit = bytes.size() - 1;  // this file fails at its very end, or a larger one before it
    std::string message;
    {
      FileSizeLimit l(limit);
      try {
        write_reconstruction(rec, tmp / "out", opt);
      } catch (const Error& e) {
        message = e.what();
      }
    }
    SCOPED_TRACE("limit " + std::to_string(limit) + ", the size of " + name + " less one");
    ASSERT_FALSE(message.empty()) << "no error";
    std::string culprit;
    for (const auto& [other, other_bytes] : files)
      if (other_bytes.size() > limit && message.find(other) != std::string::npos) culprit = other;
    EXPECT_FALSE(culprit.empty()) << "the message names none of the files larger than the limit: " << message;
    named.insert(culprit);
    EXPECT_FALSE(fs::exists(tmp / "out"));
    EXPECT_FALSE(fs::exists(tmp / "out.partial"));
  }
  std::string list;
  for (const auto& n : named) list += n + " ";
  // scene.safetensors, points.ply, viewer.html, COLMAP's points3D.txt at least
  // (the others are smaller than one written before them; see the next test).
  EXPECT_GE(named.size(), 4u) << list;
}

// Each streamed writer alone, its file cut short by the limit: a write or the
// close fails, and the error names the file.
TEST(StreamedExportErrors, EveryWriterChecksItsWrites) {
  test::ScratchDir tmp("r3_streamed_export_");
  const Reconstruction rec = synthetic_reconstruction(4, 29, 19, {}, 5, /*min_conf=*/7);
  std::vector<PointmapView> views;
  for (size_t i = 0; i < rec.images.size(); ++i) views.push_back(pointmap_view(rec, i, true));
  PointCloudOptions po;
  po.min_conf = 6;
  const PointCloud cloud = gather_point_cloud(views, po);
  std::vector<RegisteredImage> images;
  std::vector<SceneCamera> cameras;
  std::vector<size_t> counts(rec.images.size(), 0);
  for (size_t i = 0; i < rec.images.size(); ++i) {
    RegisteredImage ri;
    ri.name = "image" + std::to_string(i) + ".png";
    ri.camera = PinholeCamera::from_focal(29, 19, rec.focal_px);
    ri.cam_from_world = rec.poses[i].cam_from_world;
    images.push_back(ri);
    SceneCamera sc;
    sc.name = ri.name;
    sc.registered = true;
    sc.camera = ri.camera;
    sc.cam_from_world = ri.cam_from_world;
    cameras.push_back(sc);
  }
  for (int32_t v : cloud.image_index) ++counts[size_t(v)];
  const std::string three = fake_three_js(tmp);
  // Each writer: (where it writes, the file to cut short, how to write it all).
  const std::vector<std::tuple<std::string, std::string, std::function<void(const std::string&)>>> writers = {
      {"ply", "points.ply",
       [&](const std::string& dir) {
         PlyWriter w(dir + "/points.ply", cloud.size(), true);
         w.add(cloud);
         w.close();
       }},
      {"glb", "scene.glb",
       [&](const std::string& dir) {
         GlbWriter w(dir + "/scene.glb", cloud.size(), bounds_of(cloud), cameras, 0.1);
         w.add(cloud);
         w.close();
       }},
      {"viewer", "viewer.html",
       [&](const std::string& dir) {
         ViewerWriter w(dir + "/viewer.html", cloud.size(), cloud.size(), cameras, 0.1, three);
         w.add(cloud);
         w.close();
       }},
      {"colmap", "points3D.txt",  // the largest of its files
       [&](const std::string& dir) {
         ColmapWriter w(dir, images, counts);
         size_t at = 0;
         for (size_t i = 0; i < images.size(); ++i) {
           PointCloud part;
           for (size_t k = 0; k < counts[i]; ++k, ++at) {
             part.xyz.push_back(cloud.xyz[at]);
             part.rgb.push_back(cloud.rgb[at]);
             part.pixel_index.push_back(cloud.pixel_index[at]);
           }
           w.add_image(part);
         }
         w.close();
       }},
      {"safetensors", "scene.safetensors", [&](const std::string& dir) {
         write_safetensors_streamed(dir + "/scene.safetensors",
                                    {{"xyz", DType::F32, {int64_t(cloud.size()), 3}, [&](const SafetensorsSink& sink) {
                                        for (const auto& p : cloud.xyz) sink(p.data(), 12);
                                      }}});
       }}};
  for (const auto& [what, file, write] : writers) {
    SCOPED_TRACE(what);
    const fs::path full = tmp.path() / (what + "_full"), cut = tmp.path() / (what + "_cut");
    fs::create_directories(full);
    fs::create_directories(cut);
    write(full.string());
    const size_t size = fs::file_size(full / file);
    ASSERT_GT(size, 8192u);
    for (const size_t limit : {size / 3, size - 1}) {
      std::string message;
      {
        FileSizeLimit l(limit);
        try {
          write(cut.string());
        } catch (const Error& e) {
          message = e.what();
        }
      }
      EXPECT_NE(message.find((cut / file).string()), std::string::npos) << "limit " << limit << ": '" << message << "'";
    }
  }
  EXPECT_FALSE(fs::exists(tmp.path() / "safetensors_cut" / "scene.safetensors"));
  EXPECT_FALSE(fs::exists(tmp.path() / "safetensors_cut" / "scene.safetensors.partial"));
}

// The streamed safetensors writer checks what the callbacks hand over.
TEST(StreamedSafetensors, RefusesATensorOfTheWrongSize) {
  test::ScratchDir tmp("r3_streamed_export_");
  const std::string path = tmp / "t.safetensors";
  auto bytes = [](size_t n) {
    return [n](const SafetensorsSink& sink) {
      const std::vector<char> zeros(n, 0);
      sink(zeros.data(), zeros.size());
    };
  };
  for (size_t n : {size_t(23), size_t(25)}) {
    try {
      write_safetensors_streamed(path, {{"ok", DType::U8, {3}, bytes(3)}, {"short", DType::F32, {2, 3}, bytes(n)}});
      ADD_FAILURE() << "no error for " << n << " bytes";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("'short'"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(path));
    EXPECT_FALSE(fs::exists(path + ".partial"));
  }
  // Chunks of any size make the same file as write_safetensors.
  const std::vector<float> values = {1.5f, -2.f, 3.25f, 0.f, 7.f, 9.5f};
  write_safetensors(tmp / "a.safetensors", {{"v", HostTensor::from_floats({2, 3}, values)}}, {{"k", "v"}});
  write_safetensors_streamed(tmp / "b.safetensors", {{"v", DType::F32, {2, 3}, [&](const SafetensorsSink& sink) {
                                                       sink(values.data(), 4);
                                                       sink(values.data() + 1, 20);
                                                     }}},
                             {{"k", "v"}});
  EXPECT_EQ(read_tree(tmp.path())["a.safetensors"], read_tree(tmp.path())["b.safetensors"]);
}

}  // namespace
}  // namespace r3
