#include "pipeline/evaluation/colmap_reader.h"

#include <charconv>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include "core/error.h"

namespace r3 {

namespace {

std::string read_all(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw Error("cannot open " + path);
  std::ostringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// ---------- text ----------

class Tokens {
 public:
  Tokens(std::string_view line, const std::string& where) : s_(line), where_(where) {}
  bool empty() {
    skip();
    return pos_ >= s_.size();
  }
  std::string_view word() {
    skip();
    if (pos_ >= s_.size()) throw Error(where_ + ": line ends early");
    size_t b = pos_;
    while (pos_ < s_.size() && s_[pos_] != ' ' && s_[pos_] != '\t' && s_[pos_] != '\r') ++pos_;
    return s_.substr(b, pos_ - b);
  }
  template <class T>
  T number() {
    std::string_view w = word();
    T v{};
    auto r = std::from_chars(w.data(), w.data() + w.size(), v);
    if (r.ec != std::errc() || r.ptr != w.data() + w.size())
      throw Error(where_ + ": bad number '" + std::string(w) + "'");
    return v;
  }
  // Rest of the line (used for image names, which run to the end).
  std::string_view rest() {
    skip();
    std::string_view r = s_.substr(pos_);
    while (!r.empty() && (r.back() == '\r' || r.back() == ' ' || r.back() == '\t')) r.remove_suffix(1);
    pos_ = s_.size();
    return r;
  }

 private:
  void skip() {
    while (pos_ < s_.size() && (s_[pos_] == ' ' || s_[pos_] == '\t' || s_[pos_] == '\r')) ++pos_;
  }
  std::string_view s_;
  std::string where_;
  size_t pos_ = 0;
};

class Lines {
 public:
  explicit Lines(const std::string& path) : path_(path), data_(read_all(path)) {}
  // Next line, or false at the end.
  bool next(std::string_view* line) {
    if (pos_ >= data_.size()) return false;
    size_t e = data_.find('\n', pos_);
    if (e == std::string::npos) e = data_.size();
    *line = std::string_view(data_).substr(pos_, e - pos_);
    pos_ = e + 1;
    ++lineno_;
    return true;
  }
  // Next line that is neither blank nor a comment.
  bool next_data(std::string_view* line) {
    while (next(line)) {
      size_t b = line->find_first_not_of(" \t\r");
      if (b == std::string_view::npos || (*line)[b] == '#') continue;
      return true;
    }
    return false;
  }
  std::string where() const { return path_ + ":" + std::to_string(lineno_); }

 private:
  std::string path_, data_;
  size_t pos_ = 0;
  size_t lineno_ = 0;
};

void read_cameras_text(const std::string& path, ColmapModel& model) {
  Lines lines(path);
  std::string_view line;
  while (lines.next_data(&line)) {
    Tokens t(line, lines.where());
    ColmapCamera cam;
    cam.camera_id = t.number<uint32_t>();
    cam.model = std::string(t.word());
    cam.width = t.number<uint64_t>();
    cam.height = t.number<uint64_t>();
    const int id = colmap_camera_model_id(cam.model);
    if (id < 0) throw Error(lines.where() + ": unknown camera model '" + cam.model + "'");
    while (!t.empty()) cam.params.push_back(t.number<double>());
    if (int(cam.params.size()) != colmap_camera_model_num_params(id))
      throw Error(lines.where() + ": camera model " + cam.model + " needs " +
                  std::to_string(colmap_camera_model_num_params(id)) + " params, got " +
                  std::to_string(cam.params.size()));
    if (!model.cameras.emplace(cam.camera_id, cam).second)
      throw Error(lines.where() + ": duplicate camera id " + std::to_string(cam.camera_id));
  }
}

void read_images_text(const std::string& path, ColmapModel& model) {
  Lines lines(path);
  std::string_view line;
  while (lines.next_data(&line)) {
    Tokens t(line, lines.where());
    ColmapImage im;
    im.image_id = t.number<uint32_t>();
    for (int k = 0; k < 4; ++k) im.qvec[k] = t.number<double>();
    for (int k = 0; k < 3; ++k) im.tvec[k] = t.number<double>();
    im.camera_id = t.number<uint32_t>();
    im.name = std::string(t.rest());
    if (im.name.empty()) throw Error(lines.where() + ": image without a name");
    std::string_view pts;
    if (!lines.next(&pts)) pts = {};  // a missing POINTS2D line at EOF means none
    Tokens p(pts, lines.where());
    while (!p.empty()) {
      double x = p.number<double>(), y = p.number<double>();
      int64_t id = p.number<int64_t>();
      im.points2D_xy.emplace_back(x, y);
      im.points2D_point3D_id.push_back(id < 0 ? kColmapInvalidPoint3DId : uint64_t(id));
    }
    if (!model.images.emplace(im.image_id, std::move(im)).second)
      throw Error(lines.where() + ": duplicate image id");
  }
}

void read_points3D_text(const std::string& path, ColmapModel& model) {
  Lines lines(path);
  std::string_view line;
  while (lines.next_data(&line)) {
    Tokens t(line, lines.where());
    ColmapPoint3D pt;
    pt.point3D_id = t.number<uint64_t>();
    for (int k = 0; k < 3; ++k) pt.xyz[k] = t.number<double>();
    for (int k = 0; k < 3; ++k) {
      int c = t.number<int>();
      if (c < 0 || c > 255) throw Error(lines.where() + ": colour " + std::to_string(c) + " out of range");
      pt.rgb[k] = uint8_t(c);
    }
    pt.error = t.number<double>();
    while (!t.empty()) {
      ColmapTrackElement e;
      e.image_id = t.number<uint32_t>();
      e.point2D_idx = t.number<uint32_t>();
      pt.track.push_back(e);
    }
    if (!model.points3D.emplace(pt.point3D_id, std::move(pt)).second)
      throw Error(lines.where() + ": duplicate point3D id");
  }
}

// ---------- binary ----------

class BinIn {
 public:
  explicit BinIn(const std::string& path) : path_(path), data_(read_all(path)) {}
  template <class T>
  T get() {
    need(sizeof(T));
    T v;
    std::memcpy(&v, data_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  std::string get_string0() {
    size_t e = data_.find('\0', pos_);
    if (e == std::string::npos) throw Error(path_ + ": truncated (unterminated name at byte " + std::to_string(pos_) + ")");
    std::string s = data_.substr(pos_, e - pos_);
    pos_ = e + 1;
    return s;
  }
  // A count of records of at least `min_record_bytes` each must fit in the rest.
  uint64_t get_count(size_t min_record_bytes) {
    uint64_t n = get<uint64_t>();
    if (min_record_bytes > 0 && n > (data_.size() - pos_) / min_record_bytes)
      throw Error(path_ + ": count " + std::to_string(n) + " at byte " + std::to_string(pos_ - 8) +
                  " exceeds the file size");
    return n;
  }
  const std::string& path() const { return path_; }
  bool at_end() const { return pos_ == data_.size(); }

 private:
  void need(size_t n) {
    if (data_.size() - pos_ < n) throw Error(path_ + ": truncated at byte " + std::to_string(pos_));
  }
  std::string path_, data_;
  size_t pos_ = 0;
};

void read_cameras_binary(const std::string& path, ColmapModel& model) {
  BinIn f(path);
  const uint64_t n = f.get_count(4 + 4 + 8 + 8);
  for (uint64_t i = 0; i < n; ++i) {
    ColmapCamera cam;
    cam.camera_id = f.get<uint32_t>();
    const int model_id = f.get<int32_t>();
    cam.model = colmap_camera_model_name(model_id);
    if (cam.model.empty()) throw Error(path + ": unknown camera model id " + std::to_string(model_id));
    cam.width = f.get<uint64_t>();
    cam.height = f.get<uint64_t>();
    for (int k = 0; k < colmap_camera_model_num_params(model_id); ++k) cam.params.push_back(f.get<double>());
    if (!model.cameras.emplace(cam.camera_id, cam).second)
      throw Error(path + ": duplicate camera id " + std::to_string(cam.camera_id));
  }
  if (!f.at_end()) throw Error(path + ": trailing bytes");
}

void read_images_binary(const std::string& path, ColmapModel& model) {
  BinIn f(path);
  const uint64_t n = f.get_count(4 + 7 * 8 + 4 + 1 + 8);
  for (uint64_t i = 0; i < n; ++i) {
    ColmapImage im;
    im.image_id = f.get<uint32_t>();
    for (int k = 0; k < 4; ++k) im.qvec[k] = f.get<double>();
    for (int k = 0; k < 3; ++k) im.tvec[k] = f.get<double>();
    im.camera_id = f.get<uint32_t>();
    im.name = f.get_string0();
    const uint64_t np = f.get_count(24);
    im.points2D_xy.reserve(np);
    im.points2D_point3D_id.reserve(np);
    for (uint64_t k = 0; k < np; ++k) {
      double x = f.get<double>(), y = f.get<double>();
      im.points2D_xy.emplace_back(x, y);
      im.points2D_point3D_id.push_back(f.get<uint64_t>());
    }
    if (!model.images.emplace(im.image_id, std::move(im)).second) throw Error(path + ": duplicate image id");
  }
  if (!f.at_end()) throw Error(path + ": trailing bytes");
}

void read_points3D_binary(const std::string& path, ColmapModel& model) {
  BinIn f(path);
  const uint64_t n = f.get_count(8 + 24 + 3 + 8 + 8);
  for (uint64_t i = 0; i < n; ++i) {
    ColmapPoint3D pt;
    pt.point3D_id = f.get<uint64_t>();
    for (int k = 0; k < 3; ++k) pt.xyz[k] = f.get<double>();
    for (int k = 0; k < 3; ++k) pt.rgb[k] = f.get<uint8_t>();
    pt.error = f.get<double>();
    const uint64_t nt = f.get_count(8);
    pt.track.reserve(nt);
    for (uint64_t k = 0; k < nt; ++k) {
      ColmapTrackElement e;
      e.image_id = f.get<uint32_t>();
      e.point2D_idx = f.get<uint32_t>();
      pt.track.push_back(e);
    }
    if (!model.points3D.emplace(pt.point3D_id, std::move(pt)).second) throw Error(path + ": duplicate point3D id");
  }
  if (!f.at_end()) throw Error(path + ": trailing bytes");
}

}  // namespace

ColmapModel read_colmap_text(const std::string& dir) {
  ColmapModel model;
  read_cameras_text(dir + "/cameras.txt", model);
  read_images_text(dir + "/images.txt", model);
  read_points3D_text(dir + "/points3D.txt", model);
  return model;
}

ColmapModel read_colmap_binary(const std::string& dir) {
  ColmapModel model;
  read_cameras_binary(dir + "/cameras.bin", model);
  read_images_binary(dir + "/images.bin", model);
  read_points3D_binary(dir + "/points3D.bin", model);
  return model;
}

ColmapModel read_colmap(const std::string& dir) {
  if (std::filesystem::exists(dir + "/cameras.bin")) return read_colmap_binary(dir);
  return read_colmap_text(dir);
}

}  // namespace r3
