#include "pipeline/evaluation/seven_scenes_reader.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iomanip>

#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "pipeline/evaluation/text_matrix.h"

namespace fs = std::filesystem;

namespace r3 {

namespace {
constexpr const char* kPoseSuffix = ".pose.txt";

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::vector<std::string> pose_files(const std::string& dir) {
  std::vector<std::string> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string n = e.path().filename().string();
    if (e.is_regular_file() && n.rfind("frame-", 0) == 0 && ends_with(n, kPoseSuffix)) out.push_back(n);
  }
  std::sort(out.begin(), out.end());
  return out;
}
}  // namespace

bool is_seven_scenes_sequence(const std::string& dir) { return fs::is_directory(dir) && !pose_files(dir).empty(); }

PosedImageSet read_seven_scenes(const std::string& dir) {
  PosedImageSet set;
  set.path = dir;
  set.format = "7scenes";
  const auto files = pose_files(dir);
  if (files.empty()) throw Error(dir + ": no frame-XXXXXX.pose.txt files (not a 7-Scenes sequence folder)");
  for (const std::string& f : files) {
    const std::string stem = f.substr(0, f.size() - std::string(kPoseSuffix).size());
    const std::string path = (fs::path(dir) / f).string();
    TextMatrixFile file(path);
    const Eigen::Matrix4d m = file.read_rows(4, 4);
    const size_t last_line = file.line();
    if (!file.at_end()) throw Error(path + ": more than the 4 rows of a 4x4 pose");
    if ((m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-6)
      throw Error(path + ":" + std::to_string(last_line) + ": the last row of a camera-to-world pose must be 0 0 0 1");
    check_rotation(m.topLeftCorner<3, 3>(), path + ":" + std::to_string(last_line - 3) + "-" + std::to_string(last_line - 1));
    PosedImage im;
    im.name = stem + ".color.png";
    im.cam_from_world = Rigid3d::from_matrix(m).inverse();
    im.depth_path = (fs::path(dir) / (stem + ".depth.png")).string();
    set.images.push_back(std::move(im));
  }
  return set;
}

void write_seven_scenes_pose(const std::string& path, const Rigid3d& world_from_cam) {
  std::ofstream f(path);
  if (!f) throw Error("cannot open " + path + " for writing");
  const Eigen::Matrix4d m = world_from_cam.matrix();
  f << std::setprecision(17);
  for (int r = 0; r < 4; ++r) f << m(r, 0) << '\t' << m(r, 1) << '\t' << m(r, 2) << '\t' << m(r, 3) << "\t\n";
  if (!f) throw Error("write failed: " + path);
}

std::vector<Eigen::Vector3f> seven_scenes_depth_cloud(std::span<const PosedImage> frames, int pixel_stride) {
  if (pixel_stride < 1) throw Error("seven_scenes_depth_cloud: pixel stride " + std::to_string(pixel_stride));
  std::vector<Eigen::Vector3f> cloud;
  for (const PosedImage& im : frames) {
    if (!im.valid) continue;
    if (im.depth_path.empty()) throw Error("7-Scenes frame " + im.name + " has no depth file");
    if (!fs::is_regular_file(im.depth_path)) throw Error(im.depth_path + ": depth file missing (frame " + im.name + ")");
    const cv::Mat d = cv::imread(im.depth_path, cv::IMREAD_UNCHANGED);
    if (d.empty()) throw Error(im.depth_path + ": cannot read the depth image");
    if (d.type() != CV_16UC1) throw Error(im.depth_path + ": depth must be a single-channel 16-bit PNG (millimetres)");
    if (d.cols != kSevenScenesWidth || d.rows != kSevenScenesHeight)
      throw Error(im.depth_path + ": depth is " + std::to_string(d.cols) + "x" + std::to_string(d.rows) +
                  ", the nominal 7-Scenes intrinsics are for 640x480");
    const Rigid3d world_from_cam = im.cam_from_world.inverse();
    for (int v = 0; v < d.rows; v += pixel_stride) {
      const uint16_t* row = d.ptr<uint16_t>(v);
      for (int u = 0; u < d.cols; u += pixel_stride) {
        if (row[u] == 0 || row[u] == kSevenScenesInvalidDepth) continue;
        const double z = row[u] / 1000.0;
        const Eigen::Vector3d p((u - kSevenScenesCx) * z / kSevenScenesFocal, (v - kSevenScenesCy) * z / kSevenScenesFocal, z);
        cloud.push_back((world_from_cam * p).cast<float>());
      }
    }
  }
  return cloud;
}

}  // namespace r3
