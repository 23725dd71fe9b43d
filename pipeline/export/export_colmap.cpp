#include "pipeline/export/export_colmap.h"

#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace r3 {

static_assert(std::endian::native == std::endian::little, "COLMAP binary writer assumes a little-endian host");

namespace {

bool name_is_safe(const std::string& name) {
  if (name.empty() || name == "." || name == "..") return false;
  for (unsigned char c : name)
    if (std::isspace(c) || c == '/' || c == '\\' || c == 0) return false;
  return true;
}

void ensure_dir(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir)) throw Error("cannot create directory " + dir + ": " + ec.message());
}

// Shortest text that reads back to the same double (std::to_chars), so the
// text model round-trips exactly.
class TextOut {
 public:
  explicit TextOut(const std::string& path) : path_(path), f_(path, std::ios::binary | std::ios::trunc) {
    if (!f_) throw Error("cannot open " + path + " for writing");
    buf_.reserve(1 << 20);
  }
  TextOut& operator<<(const std::string& s) { buf_ += s; return flush_if_big(); }
  TextOut& operator<<(const char* s) { buf_ += s; return flush_if_big(); }
  TextOut& operator<<(char c) { buf_ += c; return flush_if_big(); }
  TextOut& num(double v) {
    char tmp[64];
    auto r = std::to_chars(tmp, tmp + sizeof tmp, v);
    buf_.append(tmp, r.ptr);
    return flush_if_big();
  }
  template <class I>
  TextOut& integer(I v) {
    char tmp[32];
    auto r = std::to_chars(tmp, tmp + sizeof tmp, v);
    buf_.append(tmp, r.ptr);
    return flush_if_big();
  }
  void close() {
    f_.write(buf_.data(), std::streamsize(buf_.size()));
    buf_.clear();
    f_.close();
    if (!f_) throw Error("write failed: " + path_);
  }

 private:
  TextOut& flush_if_big() {
    if (buf_.size() > (1 << 20)) {
      f_.write(buf_.data(), std::streamsize(buf_.size()));
      buf_.clear();
      if (!f_) throw Error("write failed: " + path_);
    }
    return *this;
  }
  std::string path_;
  std::ofstream f_;
  std::string buf_;
};

class BinOut {
 public:
  explicit BinOut(const std::string& path) : path_(path), f_(path, std::ios::binary | std::ios::trunc) {
    if (!f_) throw Error("cannot open " + path + " for writing");
  }
  template <class T>
  void put(T v) {
    char tmp[sizeof(T)];
    std::memcpy(tmp, &v, sizeof(T));
    buf_.append(tmp, sizeof(T));
    if (buf_.size() > (1 << 20)) flush();
  }
  void put_string0(const std::string& s) {
    buf_ += s;
    buf_ += '\0';
  }
  void close() {
    flush();
    f_.close();
    if (!f_) throw Error("write failed: " + path_);
  }

 private:
  void flush() {
    f_.write(buf_.data(), std::streamsize(buf_.size()));
    buf_.clear();
    if (!f_) throw Error("write failed: " + path_);
  }
  std::string path_;
  std::ofstream f_;
  std::string buf_;
};

void check_camera(const ColmapCamera& cam) {
  const int id = colmap_camera_model_id(cam.model);
  if (id < 0) throw Error("COLMAP camera " + std::to_string(cam.camera_id) + ": unknown model '" + cam.model + "'");
  if (int(cam.params.size()) != colmap_camera_model_num_params(id))
    throw Error("COLMAP camera " + std::to_string(cam.camera_id) + ": model " + cam.model + " takes " +
                std::to_string(colmap_camera_model_num_params(id)) + " params, got " +
                std::to_string(cam.params.size()));
}

void check_image(const ColmapImage& im) {
  if (!name_is_safe(im.name)) throw Error("COLMAP image " + std::to_string(im.image_id) + ": unsafe name '" + im.name + "'");
  if (im.points2D_xy.size() != im.points2D_point3D_id.size())
    throw Error("COLMAP image " + im.name + ": points2D arrays differ in size");
}

}  // namespace

std::string colmap_safe_name(const std::string& name) {
  std::string out;
  for (unsigned char c : name) out += (std::isspace(c) || c == '/' || c == '\\' || c == 0) ? '_' : char(c);
  if (out.empty() || out == "." || out == "..") out = "image";
  return out;
}

namespace {

// Image `index` of the registered images as COLMAP's image and camera `index + 1`.
ColmapImage colmap_image(size_t index, const RegisteredImage& im) {
  if (!name_is_safe(im.name)) throw Error("COLMAP export: image name '" + im.name + "' is not COLMAP-safe");
  if (im.camera.width <= 0 || im.camera.height <= 0)
    throw Error("COLMAP export: image '" + im.name + "' has size " + std::to_string(im.camera.width) + "x" +
                std::to_string(im.camera.height));
  ColmapImage ci;
  ci.image_id = uint32_t(index + 1);
  ci.camera_id = ci.image_id;
  ci.name = im.name;
  const Eigen::Quaterniond q = im.cam_from_world.quaternion();
  ci.qvec = {q.w(), q.x(), q.y(), q.z()};
  ci.tvec = im.cam_from_world.translation;
  return ci;
}

ColmapCamera colmap_camera(size_t index, const RegisteredImage& im) {
  ColmapCamera cam;
  cam.camera_id = uint32_t(index + 1);
  cam.model = "PINHOLE";
  cam.width = uint64_t(im.camera.width);
  cam.height = uint64_t(im.camera.height);
  cam.params = {im.camera.fx, im.camera.fy, im.camera.cx + 0.5, im.camera.cy + 0.5};
  return cam;
}

// Point `pid` seen at pixel `pix` of `im` (COLMAP image `ci`): its one-observation
// track, the POINTS2D entry referring back to it, and its reprojection error.
// `p` names the point in messages.
ColmapPoint3D colmap_point(uint64_t pid, size_t p, const RegisteredImage& im, ColmapImage& ci, int32_t pix,
                           const Eigen::Vector3f& xyz, const std::array<uint8_t, 3>& rgb) {
  const PinholeCamera& cam = im.camera;
  if (pix < 0 || int64_t(pix) >= int64_t(cam.width) * cam.height)
    throw Error("COLMAP export: point " + std::to_string(p) + " has pixel index " + std::to_string(pix) +
                " outside image '" + im.name + "'");
  const int x = pix % cam.width, y = pix / cam.width;
  ColmapPoint3D pt;
  pt.point3D_id = pid;
  pt.xyz = xyz.cast<double>();
  pt.rgb = rgb;
  const Eigen::Vector3d pc = im.cam_from_world * pt.xyz;
  pt.error = pc.z() > 0 ? (cam.project(pc) - Eigen::Vector2d(x, y)).norm() : 1e9;  // behind the camera
  if (!std::isfinite(pt.error)) pt.error = 1e9;
  pt.track.push_back({ci.image_id, uint32_t(ci.points2D_xy.size())});
  ci.points2D_xy.emplace_back(x + 0.5, y + 0.5);
  ci.points2D_point3D_id.push_back(pid);
  return pt;
}

}  // namespace

ColmapModel build_colmap_model(std::span<const RegisteredImage> images, const PointCloud& cloud) {
  ColmapModel model;
  for (size_t i = 0; i < images.size(); ++i) {
    ColmapImage ci = colmap_image(i, images[i]);
    model.cameras[ci.camera_id] = colmap_camera(i, images[i]);
    model.images[ci.image_id] = std::move(ci);
  }
  const size_t n = cloud.size();
  if (cloud.rgb.size() != n || cloud.image_index.size() != n || cloud.pixel_index.size() != n)
    throw Error("COLMAP export: point cloud arrays differ in size (image/pixel indices are required)");
  for (size_t p = 0; p < n; ++p) {
    const int32_t v = cloud.image_index[p];
    if (v < 0 || size_t(v) >= images.size())
      throw Error("COLMAP export: point " + std::to_string(p) + " refers to image " + std::to_string(v) + " of " +
                  std::to_string(images.size()));
    const uint64_t pid = uint64_t(p + 1);
    ColmapPoint3D pt = colmap_point(pid, p, images[size_t(v)], model.images[uint32_t(v + 1)], cloud.pixel_index[p],
                                    cloud.xyz[p], cloud.rgb[p]);
    model.points3D.emplace_hint(model.points3D.end(), pid, std::move(pt));
  }
  return model;
}

namespace {

// The files' headers and records, one function each, shared by the model
// writers and ColmapWriter so that both write the same bytes.
void text_cameras_header(TextOut& f, size_t cameras) {
  f << "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
    << "# Number of cameras: ";
  f.integer(cameras) << '\n';
}

void text_camera(TextOut& f, const ColmapCamera& cam) {
  check_camera(cam);
  f.integer(cam.camera_id) << ' ' << cam.model << ' ';
  f.integer(cam.width) << ' ';
  f.integer(cam.height);
  for (double p : cam.params) f << ' ', f.num(p);
  f << '\n';
}

void text_images_header(TextOut& f, size_t images, size_t observations) {
  f << "# Image list with two lines of data per image:\n"
    << "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
    << "#   POINTS2D[] as (X, Y, POINT3D_ID)\n# Number of images: ";
  f.integer(images) << ", mean observations per image: ";
  f.num(images == 0 ? 0.0 : double(observations) / double(images)) << '\n';
}

void text_image(TextOut& f, const ColmapImage& im) {
  check_image(im);
  f.integer(im.image_id);
  for (int k = 0; k < 4; ++k) f << ' ', f.num(im.qvec[k]);
  for (int k = 0; k < 3; ++k) f << ' ', f.num(im.tvec[k]);
  f << ' ';
  f.integer(im.camera_id) << ' ' << im.name << '\n';
  for (size_t k = 0; k < im.points2D_xy.size(); ++k) {
    if (k) f << ' ';
    f.num(im.points2D_xy[k].x()) << ' ';
    f.num(im.points2D_xy[k].y()) << ' ';
    if (im.points2D_point3D_id[k] == kColmapInvalidPoint3DId) f << "-1";
    else f.integer(im.points2D_point3D_id[k]);
  }
  f << '\n';
}

void text_points_header(TextOut& f, size_t points, size_t track_elements) {
  f << "# 3D point list with one line of data per point:\n"
    << "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n# Number of points: ";
  f.integer(points) << ", mean track length: ";
  f.num(points == 0 ? 0.0 : double(track_elements) / double(points)) << '\n';
}

void text_point(TextOut& f, const ColmapPoint3D& pt) {
  f.integer(pt.point3D_id);
  for (int k = 0; k < 3; ++k) f << ' ', f.num(pt.xyz[k]);
  for (int k = 0; k < 3; ++k) f << ' ', f.integer(int(pt.rgb[k]));
  f << ' ';
  f.num(pt.error);
  for (const auto& t : pt.track) {
    f << ' ';
    f.integer(t.image_id) << ' ';
    f.integer(t.point2D_idx);
  }
  f << '\n';
}

void bin_camera(BinOut& f, const ColmapCamera& cam) {
  check_camera(cam);
  f.put<uint32_t>(cam.camera_id);
  f.put<int32_t>(colmap_camera_model_id(cam.model));
  f.put<uint64_t>(cam.width);
  f.put<uint64_t>(cam.height);
  for (double p : cam.params) f.put<double>(p);
}

void bin_image(BinOut& f, const ColmapImage& im) {
  check_image(im);
  f.put<uint32_t>(im.image_id);
  for (int k = 0; k < 4; ++k) f.put<double>(im.qvec[k]);
  for (int k = 0; k < 3; ++k) f.put<double>(im.tvec[k]);
  f.put<uint32_t>(im.camera_id);
  f.put_string0(im.name);
  f.put<uint64_t>(im.points2D_xy.size());
  for (size_t k = 0; k < im.points2D_xy.size(); ++k) {
    f.put<double>(im.points2D_xy[k].x());
    f.put<double>(im.points2D_xy[k].y());
    f.put<uint64_t>(im.points2D_point3D_id[k]);
  }
}

void bin_point(BinOut& f, const ColmapPoint3D& pt) {
  f.put<uint64_t>(pt.point3D_id);
  for (int k = 0; k < 3; ++k) f.put<double>(pt.xyz[k]);
  for (int k = 0; k < 3; ++k) f.put<uint8_t>(pt.rgb[k]);
  f.put<double>(pt.error);
  f.put<uint64_t>(pt.track.size());
  for (const auto& t : pt.track) {
    f.put<uint32_t>(t.image_id);
    f.put<uint32_t>(t.point2D_idx);
  }
}

}  // namespace

void write_colmap_text(const ColmapModel& model, const std::string& dir) {
  ensure_dir(dir);
  {
    TextOut f(dir + "/cameras.txt");
    text_cameras_header(f, model.cameras.size());
    for (const auto& [id, cam] : model.cameras) text_camera(f, cam);
    f.close();
  }
  {
    size_t obs = 0;
    for (const auto& [id, im] : model.images) obs += im.points2D_xy.size();
    TextOut f(dir + "/images.txt");
    text_images_header(f, model.images.size(), obs);
    for (const auto& [id, im] : model.images) text_image(f, im);
    f.close();
  }
  {
    size_t track = 0;
    for (const auto& [id, pt] : model.points3D) track += pt.track.size();
    TextOut f(dir + "/points3D.txt");
    text_points_header(f, model.points3D.size(), track);
    for (const auto& [id, pt] : model.points3D) text_point(f, pt);
    f.close();
  }
}

void write_colmap_binary(const ColmapModel& model, const std::string& dir) {
  ensure_dir(dir);
  {
    BinOut f(dir + "/cameras.bin");
    f.put<uint64_t>(model.cameras.size());
    for (const auto& [id, cam] : model.cameras) bin_camera(f, cam);
    f.close();
  }
  {
    BinOut f(dir + "/images.bin");
    f.put<uint64_t>(model.images.size());
    for (const auto& [id, im] : model.images) bin_image(f, im);
    f.close();
  }
  {
    BinOut f(dir + "/points3D.bin");
    f.put<uint64_t>(model.points3D.size());
    for (const auto& [id, pt] : model.points3D) bin_point(f, pt);
    f.close();
  }
}

struct ColmapWriter::Files {
  TextOut images_txt, points_txt;
  BinOut images_bin, points_bin;
  explicit Files(const std::string& dir)
      : images_txt(dir + "/images.txt"), points_txt(dir + "/points3D.txt"), images_bin(dir + "/images.bin"),
        points_bin(dir + "/points3D.bin") {}
};

ColmapWriter::ColmapWriter(const std::string& dir, std::span<const RegisteredImage> images,
                           std::span<const size_t> points_per_image)
    : images_(images), points_per_image_(points_per_image.begin(), points_per_image.end()) {
  if (points_per_image.size() != images.size())
    throw Error("COLMAP export: " + std::to_string(images.size()) + " images but " +
                std::to_string(points_per_image.size()) + " point counts");
  ensure_dir(dir);
  {
    TextOut txt(dir + "/cameras.txt");
    BinOut bin(dir + "/cameras.bin");
    text_cameras_header(txt, images.size());
    bin.put<uint64_t>(images.size());
    for (size_t i = 0; i < images.size(); ++i) {
      colmap_image(i, images[i]);  // checks the name and size before anything is written
      const ColmapCamera cam = colmap_camera(i, images[i]);
      text_camera(txt, cam);
      bin_camera(bin, cam);
    }
    txt.close();
    bin.close();
  }
  size_t points = 0;
  for (size_t c : points_per_image) points += c;
  files_ = std::make_unique<Files>(dir);
  text_images_header(files_->images_txt, images.size(), points);
  files_->images_bin.put<uint64_t>(images.size());
  text_points_header(files_->points_txt, points, points);  // one observation per point
  files_->points_bin.put<uint64_t>(points);
}

ColmapWriter::~ColmapWriter() = default;

void ColmapWriter::add_image(const PointCloud& points) {
  if (next_image_ >= images_.size())
    throw Error("COLMAP export: more than the " + std::to_string(images_.size()) + " images announced");
  const size_t i = next_image_++;
  if (points.size() != points_per_image_[i] || points.rgb.size() != points.size() ||
      points.pixel_index.size() != points.size())
    throw Error("COLMAP export: image '" + images_[i].name + "' was announced with " +
                std::to_string(points_per_image_[i]) + " points but has " + std::to_string(points.size()) +
                " (image/pixel indices are required)");
  ColmapImage ci = colmap_image(i, images_[i]);
  for (size_t k = 0; k < points.size(); ++k) {
    const ColmapPoint3D pt = colmap_point(uint64_t(next_point_ + k + 1), next_point_ + k, images_[i], ci,
                                          points.pixel_index[k], points.xyz[k], points.rgb[k]);
    text_point(files_->points_txt, pt);
    bin_point(files_->points_bin, pt);
  }
  next_point_ += points.size();
  text_image(files_->images_txt, ci);
  bin_image(files_->images_bin, ci);
}

void ColmapWriter::close() {
  if (next_image_ != images_.size())
    throw Error("COLMAP export: " + std::to_string(next_image_) + " of the " + std::to_string(images_.size()) +
                " images announced were written");
  files_->images_txt.close();
  files_->points_txt.close();
  files_->images_bin.close();
  files_->points_bin.close();
}

void write_image_folder(const std::string& dir, std::span<const RegisteredImage> images,
                        std::span<const PointmapView> views) {
  if (images.size() != views.size())
    throw Error("write_image_folder: " + std::to_string(images.size()) + " images but " +
                std::to_string(views.size()) + " views");
  ensure_dir(dir);
  for (size_t i = 0; i < images.size(); ++i) {
    const PointmapView& v = views[i];
    const std::string& name = images[i].name;
    if (!name_is_safe(name)) throw Error("write_image_folder: unsafe image name '" + name + "'");
    if (v.width <= 0 || v.height <= 0 || v.rgb.size() != size_t(v.width) * size_t(v.height) * 3)
      throw Error("write_image_folder: image '" + name + "' has no rgb of size " + std::to_string(v.width) + "x" +
                  std::to_string(v.height));
    cv::Mat rgb(v.height, v.width, CV_8UC3, const_cast<uint8_t*>(v.rgb.data()));
    cv::Mat bgr;
    cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
    const std::string path = dir + "/" + name;
    bool ok = false;
    try {
      ok = cv::imwrite(path, bgr);
    } catch (const cv::Exception& e) {
      throw Error("cannot write " + path + ": " + e.what());
    }
    if (!ok) throw Error("cannot write " + path);
  }
}

}  // namespace r3
