#include "pipeline/image/image_io.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <system_error>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "pipeline/image/jpeg_decoder.h"
#include "pipeline/image/png_decoder.h"

namespace r3 {
namespace fs = std::filesystem;
namespace {

// The most names one "not images" line lists before "and N more".
constexpr size_t kNamesPerNote = 10;

std::string names_text(const std::vector<std::string>& names) {
  std::string out;
  for (size_t i = 0; i < names.size() && i < kNamesPerNote; ++i) out += (i ? ", " : "") + names[i];
  if (names.size() > kNamesPerNote) out += " and " + std::to_string(names.size() - kNamesPerNote) + " more";
  return out;
}

DecodedImage decode_with_opencv(std::span<const uint8_t> bytes, ImageFormat format) {
  cv::Mat bgr;
  try {
    // IMREAD_COLOR: 8-bit, 3 channels, alpha stripped, gray replicated, EXIF orientation applied.
    bgr = cv::imdecode(cv::Mat(1, int(bytes.size()), CV_8UC1, const_cast<uint8_t*>(bytes.data())), cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    throw Error(std::string("cannot decode the ") + image_format_name(format) + " image: " + e.what());
  }
  if (bgr.empty() || bgr.type() != CV_8UC3)
    throw Error(std::string("corrupt or unsupported ") + image_format_name(format) + " image");
  DecodedImage out;
  cv::cvtColor(bgr, out.rgb, cv::COLOR_BGR2RGB);
  return out;
}

}  // namespace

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

std::vector<std::string> list_images(const std::string& folder, std::vector<std::string>* not_images) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) throw Error("image folder not found: " + folder);
  std::vector<std::string> names, others;
  for (fs::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    std::error_code fec;
    if (!fs::is_regular_file(it->path(), fec)) continue;  // folders and the like are not files to mention
    (is_supported_image_name(name) ? names : others).push_back(name);
  }
  if (ec) throw Error("cannot list image folder " + folder + ": " + ec.message());
  // std::string compares bytes as unsigned char; for UTF-8 names that is code-point order.
  std::sort(names.begin(), names.end());
  std::sort(others.begin(), others.end());
  if (names.empty())
    throw Error("no images (.jpg .jpeg .png .webp .bmp .tif .tiff) found in folder " + folder +
                (others.empty() ? "" : " (it holds " + names_text(others) + ")"));
  if (not_images) *not_images = others;
  std::vector<std::string> paths;
  paths.reserve(names.size());
  for (const auto& n : names) paths.push_back((fs::path(folder) / n).string());
  return paths;
}

std::vector<std::string> resolve_image_inputs(const std::vector<std::string>& inputs, std::vector<std::string>* notes) {
  std::vector<std::string> paths;
  for (const auto& in : inputs) {
    std::error_code ec;
    if (fs::is_directory(in, ec)) {
      std::vector<std::string> others;
      const auto listed = list_images(in, &others);
      paths.insert(paths.end(), listed.begin(), listed.end());
      if (notes && !others.empty())
        notes->push_back("skipped " + std::to_string(others.size()) + " file" + (others.size() == 1 ? "" : "s") + " in " +
                         in + (others.size() == 1 ? " that is not an image" : " that are not images") +
                         " (by extension): " + names_text(others));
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

DecodedImage decode_image(std::span<const uint8_t> bytes, int64_t max_pixels) {
  const ImageHeader header = probe_image(bytes);
  check_pixel_count(header.width, header.height, max_pixels);
  switch (header.format) {
    case ImageFormat::Jpeg: return decode_jpeg(bytes, max_pixels);
    case ImageFormat::Png: return decode_png(bytes, max_pixels);
    default: return decode_with_opencv(bytes, header.format);
  }
}

cv::Mat read_image_rgb(const std::string& path, std::vector<std::string>* warnings, int64_t max_pixels) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw BadImage(path, "image not found");
  // Read the bytes ourselves so that a missing permission and a corrupt file give distinct messages.
  std::ifstream f(path, std::ios::binary);
  if (!f) throw BadImage(path, "cannot open the file");
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (f.bad()) throw BadImage(path, "cannot read the file");
  DecodedImage decoded;
  try {
    decoded = decode_image(bytes, max_pixels);
  } catch (const Error& e) {
    throw BadImage(path, e.what());
  }
  if (warnings)
    for (const auto& w : decoded.warnings) warnings->push_back(path + ": " + w);
  return std::move(decoded.rgb);
}

}  // namespace r3
