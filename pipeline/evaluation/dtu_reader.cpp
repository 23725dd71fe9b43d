#include "pipeline/evaluation/dtu_reader.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iomanip>

#include <Eigen/LU>
#include <Eigen/QR>

#include "core/error.h"
#include "pipeline/evaluation/text_matrix.h"

namespace fs = std::filesystem;

namespace r3 {

namespace {

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

struct CameraFiles {
  std::vector<fs::path> cam_txt, pos_txt;
};

CameraFiles camera_files(const std::string& dir) {
  CameraFiles out;
  for (const fs::path& sub : {fs::path(dir) / "Cameras", fs::path(dir) / "Calibration" / "cal18"}) {
    std::error_code ec;
    if (!fs::is_directory(sub, ec)) continue;
    for (const auto& e : fs::directory_iterator(sub, ec)) {
      const std::string n = e.path().filename().string();
      if (!e.is_regular_file()) continue;
      if (ends_with(n, "_cam.txt")) out.cam_txt.push_back(e.path());
      else if (n.rfind("pos_", 0) == 0 && ends_with(n, ".txt")) out.pos_txt.push_back(e.path());
    }
  }
  std::sort(out.cam_txt.begin(), out.cam_txt.end());
  std::sort(out.pos_txt.begin(), out.pos_txt.end());
  return out;
}

PosedImage read_cam_txt(const fs::path& p) {
  const std::string path = p.string();
  TextMatrixFile f(path);
  if (!f.find_word("extrinsic")) throw Error(path + ": no 'extrinsic' line (MVSNet camera file expected)");
  const Eigen::Matrix4d e = f.read_rows(4, 4);
  const size_t last = f.line();
  if ((e.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-6)
    throw Error(path + ":" + std::to_string(last) + ": the last extrinsic row must be 0 0 0 1");
  check_rotation(e.topLeftCorner<3, 3>(), path + ":" + std::to_string(last - 3) + "-" + std::to_string(last - 1));
  if (!f.find_word("intrinsic")) throw Error(path + ": no 'intrinsic' line after the extrinsic");
  f.read_rows(3, 3);  // checked for shape and finiteness; the metrics use poses only
  PosedImage im;
  const std::string n = p.filename().string();
  im.name = n.substr(0, n.size() - std::string("_cam.txt").size());
  im.cam_from_world = Rigid3d::from_matrix(e);
  return im;
}

PosedImage read_pos_txt(const fs::path& p) {
  const std::string path = p.string();
  TextMatrixFile f(path);
  const Eigen::Matrix<double, 3, 4> P = f.read_rows(3, 4);
  if (!f.at_end()) throw Error(path + ": more than the 3 rows of a 3x4 projection matrix");
  Eigen::Matrix3d M = P.leftCols<3>();
  Eigen::Vector3d p4 = P.col(3);
  if (std::abs(M.determinant()) < 1e-12 * std::pow(M.norm(), 3))
    throw Error(path + ":1-3: the projection's 3x3 part is singular");
  if (M.determinant() < 0) {  // P is defined up to scale; pick the sign with det(R) = +1
    M = -M;
    p4 = -p4;
  }
  // RQ decomposition M = K R from the QR of the row-reversed transpose.
  Eigen::Matrix3d J = Eigen::Matrix3d::Zero();
  J(0, 2) = J(1, 1) = J(2, 0) = 1;
  Eigen::HouseholderQR<Eigen::Matrix3d> qr((J * M).transpose());
  Eigen::Matrix3d Q = qr.householderQ();
  Eigen::Matrix3d R = qr.matrixQR().triangularView<Eigen::Upper>();
  Eigen::Matrix3d K = J * R.transpose() * J;
  Eigen::Matrix3d rot = J * Q.transpose();
  // Positive diagonal of K: K D, D rot with D = diag(sign).
  for (int i = 0; i < 3; ++i)
    if (K(i, i) < 0) {
      K.col(i) *= -1;
      rot.row(i) *= -1;
    }
  check_rotation(rot, path + ":1-3");
  PosedImage im;
  const std::string n = p.stem().string();  // pos_001
  im.name = "rect_" + n.substr(4);
  im.cam_from_world.rotation = rot;
  im.cam_from_world.translation = K.inverse() * p4;
  return im;
}

}  // namespace

bool is_dtu_scan(const std::string& dir) {
  const auto files = camera_files(dir);
  return !files.cam_txt.empty() || !files.pos_txt.empty();
}

PosedImageSet read_dtu(const std::string& dir) {
  PosedImageSet set;
  set.path = dir;
  set.format = "dtu";
  const auto files = camera_files(dir);
  if (files.cam_txt.empty() && files.pos_txt.empty())
    throw Error(dir + ": no DTU camera files (Cameras/*_cam.txt or Calibration/cal18/pos_*.txt)");
  // MVSNet cameras when present (they are the ones whose image names users have), else the calibration.
  if (!files.cam_txt.empty())
    for (const auto& p : files.cam_txt) set.images.push_back(read_cam_txt(p));
  else
    for (const auto& p : files.pos_txt) set.images.push_back(read_pos_txt(p));
  return set;
}

std::string dtu_reference_cloud(const std::string& dir) {
  std::vector<std::string> found;
  for (const fs::path& sub : {fs::path(dir) / "STL", fs::path(dir) / "Points" / "stl"}) {
    std::error_code ec;
    if (!fs::is_directory(sub, ec)) continue;
    for (const auto& e : fs::directory_iterator(sub, ec)) {
      const std::string n = e.path().filename().string();
      if (e.is_regular_file() && n.rfind("stl", 0) == 0 && ends_with(n, "_total.ply")) found.push_back(e.path().string());
    }
  }
  std::sort(found.begin(), found.end());
  if (found.size() > 1)
    throw Error(dir + ": several STL reference clouds (" + found[0] + ", " + found[1] + "); pass one with --points");
  return found.empty() ? "" : found[0];
}

void write_dtu_cam_txt(const std::string& path, const Rigid3d& cam_from_world, const Eigen::Matrix3d& K) {
  std::ofstream f(path);
  if (!f) throw Error("cannot open " + path + " for writing");
  f << std::setprecision(17) << "extrinsic\n";
  const Eigen::Matrix4d e = cam_from_world.matrix();
  for (int r = 0; r < 4; ++r) f << e(r, 0) << ' ' << e(r, 1) << ' ' << e(r, 2) << ' ' << e(r, 3) << '\n';
  f << "\nintrinsic\n";
  for (int r = 0; r < 3; ++r) f << K(r, 0) << ' ' << K(r, 1) << ' ' << K(r, 2) << '\n';
  f << "\n425 2.5\n";
  if (!f) throw Error("write failed: " + path);
}

}  // namespace r3
