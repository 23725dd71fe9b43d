#include "pipeline/image/image_io.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <system_error>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace r3 {
namespace fs = std::filesystem;

bool is_supported_image_name(const std::string& name) {
  std::string lower = name;
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  static const char* const kExtensions[] = {".jpg", ".jpeg", ".png", ".webp", ".bmp", ".tif", ".tiff"};
  for (const char* ext : kExtensions) {
    const std::string e(ext);
    if (lower.size() > e.size() && lower.compare(lower.size() - e.size(), e.size(), e) == 0) return true;
  }
  return false;
}

std::vector<std::string> list_images(const std::string& folder) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) throw Error("image folder not found: " + folder);
  std::vector<std::string> names;
  for (fs::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    std::error_code fec;
    if (is_supported_image_name(name) && fs::is_regular_file(it->path(), fec)) names.push_back(name);
  }
  if (ec) throw Error("cannot list image folder " + folder + ": " + ec.message());
  // std::string compares bytes as unsigned char; for UTF-8 names that is code-point order.
  std::sort(names.begin(), names.end());
  if (names.empty())
    throw Error("no images (.jpg .jpeg .png .webp .bmp .tif .tiff) found in folder " + folder);
  std::vector<std::string> paths;
  paths.reserve(names.size());
  for (const auto& n : names) paths.push_back((fs::path(folder) / n).string());
  return paths;
}

std::vector<std::string> resolve_image_inputs(const std::vector<std::string>& inputs) {
  std::vector<std::string> paths;
  for (const auto& in : inputs) {
    std::error_code ec;
    if (fs::is_directory(in, ec)) {
      const auto listed = list_images(in);
      paths.insert(paths.end(), listed.begin(), listed.end());
    } else if (fs::exists(in, ec)) {
      if (!is_supported_image_name(fs::path(in).filename().string()))
        throw Error("unsupported image type (expected .jpg .jpeg .png .webp .bmp .tif .tiff): " + in);
      paths.push_back(in);
    } else {
      throw Error("image not found: " + in);
    }
  }
  if (paths.empty()) throw Error("no input images given");
  return paths;
}

cv::Mat read_image_rgb(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw Error("image not found: " + path);
  // Read the bytes ourselves so that a missing permission and a corrupt file give
  // distinct messages; imdecode applies the EXIF orientation like imread.
  std::ifstream f(path, std::ios::binary);
  if (!f) throw Error("cannot open image: " + path);
  std::vector<uchar> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (bytes.empty()) throw Error("empty image file: " + path);
  cv::Mat bgr;
  try {
    // IMREAD_COLOR: 8-bit, 3 channels, alpha stripped, gray replicated, EXIF orientation applied.
    bgr = cv::imdecode(bytes, cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    throw Error("cannot decode image " + path + ": " + e.what());
  }
  if (bgr.empty() || bgr.type() != CV_8UC3) throw Error("cannot decode image (corrupt or unsupported): " + path);
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return rgb;
}

}  // namespace r3
