#include "pipeline/image/preprocess.h"

#include <algorithm>
#include <cfenv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>

#include "core/error.h"
#include "pipeline/image/image_io.h"
#include "pipeline/image/pil_resample.h"

namespace r3 {
namespace {

// Python's round() on a float64: round half to even (the default FP rounding mode).
int round_half_even(double v) { return static_cast<int>(std::nearbyint(v)); }

std::string size_str(int w, int h) { return std::to_string(w) + "x" + std::to_string(h); }

// Guards against absurd allocations from extreme aspect ratios (224 mode scales the short side).
constexpr int64_t kMaxResizedPixels = int64_t{1} << 28;

}  // namespace

Eigen::Vector2d PixelMapping::scale() const {
  const double ax = static_cast<double>(crop_w) / final_w, bx = static_cast<double>(orig_w) / resized_w;
  const double ay = static_cast<double>(crop_h) / final_h, by = static_cast<double>(orig_h) / resized_h;
  return {ax * bx, ay * by};
}

Eigen::Vector2d PixelMapping::offset() const {
  // processed -> crop: (p+0.5)*a-0.5; crop -> resized: +crop_x; resized -> original: (r+0.5)*b-0.5.
  const Eigen::Vector2d s = scale();
  const double bx = static_cast<double>(orig_w) / resized_w, by = static_cast<double>(orig_h) / resized_h;
  return {0.5 * s.x() + crop_x * bx - 0.5, 0.5 * s.y() + crop_y * by - 0.5};
}

ResizeCropPlan plan_resize_crop(int orig_w, int orig_h, int size, bool square_ok) {
  if (orig_w <= 0 || orig_h <= 0) throw Error("invalid image size " + size_str(orig_w, orig_h));
  if (size <= 0) throw Error("invalid image size setting " + std::to_string(size));
  // Python evaluates these in float64; keep the same operation order.
  int long_edge = size;
  if (size == 224) {
    const double ratio = std::max(static_cast<double>(orig_w) / orig_h, static_cast<double>(orig_h) / orig_w);
    long_edge = round_half_even(224.0 * ratio);
  }
  const int s = std::max(orig_w, orig_h);
  ResizeCropPlan p;
  p.lanczos = s > long_edge;
  p.resized_w = round_half_even(static_cast<double>(int64_t{orig_w} * long_edge) / s);
  p.resized_h = round_half_even(static_cast<double>(int64_t{orig_h} * long_edge) / s);
  if (p.resized_w <= 0 || p.resized_h <= 0 ||
      int64_t{p.resized_w} * p.resized_h > kMaxResizedPixels)
    throw Error("image of " + size_str(orig_w, orig_h) + " cannot be resized to a usable size (" +
                size_str(p.resized_w, p.resized_h) + ")");
  const int cx = p.resized_w / 2, cy = p.resized_h / 2;
  if (size == 224) {
    const int half = std::min(cx, cy);
    p.crop_x = cx - half;
    p.crop_y = cy - half;
    p.crop_w = p.crop_h = 2 * half;
  } else {
    const int halfw = ((2 * cx) / 16) * 8;
    int halfh = ((2 * cy) / 16) * 8;
    // Official: halfh = 3*halfw/4 (a float); halfw is a multiple of 8, so it is exact.
    if (!square_ok && p.resized_w == p.resized_h) halfh = 3 * halfw / 4;
    p.crop_x = cx - halfw;
    p.crop_y = cy - halfh;
    p.crop_w = 2 * halfw;
    p.crop_h = 2 * halfh;
  }
  if (p.crop_w <= 0 || p.crop_h <= 0)
    throw Error("image of " + size_str(orig_w, orig_h) + " is too small or too elongated: its crop is empty");
  return p;
}

std::vector<float> rgb_to_network_input(const cv::Mat& rgb) {
  if (rgb.type() != CV_8UC3) throw Error("rgb_to_network_input: expected CV_8UC3");
  const int h = rgb.rows, w = rgb.cols;
  std::vector<float> out(static_cast<size_t>(3) * h * w);
  for (int y = 0; y < h; ++y) {
    const uint8_t* row = rgb.ptr<uint8_t>(y);
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c)
        // ToTensor (u8/255 in float32) then Normalize(0.5, 0.5); /0.5 is exactly *2.
        out[(static_cast<size_t>(c) * h + y) * w + x] = (static_cast<float>(row[x * 3 + c]) / 255.f - 0.5f) * 2.f;
  }
  return out;
}

PreprocessedImage preprocess_image(const cv::Mat& rgb, int size, bool square_ok, int consistent_w,
                                   int consistent_h) {
  if (rgb.empty() || rgb.type() != CV_8UC3) throw Error("preprocess_image: expected a CV_8UC3 RGB image");
  const ResizeCropPlan plan = plan_resize_crop(rgb.cols, rgb.rows, size, square_ok);
  cv::Mat resized = pil_resize(rgb, plan.resized_w, plan.resized_h,
                               plan.lanczos ? ResampleFilter::Lanczos : ResampleFilter::Bicubic);
  cv::Mat img = resized(cv::Rect(plan.crop_x, plan.crop_y, plan.crop_w, plan.crop_h)).clone();
  if (consistent_w > 0 && consistent_h > 0)
    img = pil_resize(img, consistent_w, consistent_h, ResampleFilter::Bicubic);  // Image.resize default

  PreprocessedImage out;
  out.rgb = img;
  out.width = img.cols;
  out.height = img.rows;
  out.chw = rgb_to_network_input(img);
  PixelMapping& m = out.to_original;
  m.orig_w = rgb.cols;
  m.orig_h = rgb.rows;
  m.resized_w = plan.resized_w;
  m.resized_h = plan.resized_h;
  m.crop_x = plan.crop_x;
  m.crop_y = plan.crop_y;
  m.crop_w = plan.crop_w;
  m.crop_h = plan.crop_h;
  m.final_w = img.cols;
  m.final_h = img.rows;
  return out;
}

std::string skipped_images_text(const std::vector<SkippedImage>& skipped, size_t named) {
  std::string out;
  for (size_t i = 0; i < skipped.size() && i < named; ++i)
    out += (i ? "; " : "") + skipped[i].path + ": " + skipped[i].reason;
  if (skipped.size() > named) out += "; and " + std::to_string(skipped.size() - named) + " more";
  return out;
}

LoadedImages load_images(const std::vector<std::string>& paths, const LoadImagesOptions& options) {
  if (paths.empty()) throw Error("load_images: no images given");
  LoadedImages out;
  out.images.reserve(paths.size());
  for (const auto& path : paths) {
    const std::string name = std::filesystem::path(path).filename().string();
    const int cw = options.consistent_shape && !out.images.empty() ? out.images.front().width : 0;
    const int ch = options.consistent_shape && !out.images.empty() ? out.images.front().height : 0;
    PreprocessedImage img;
    try {
      std::vector<std::string> decoder_warnings;
      const cv::Mat rgb = read_image_rgb(path, &decoder_warnings);
      try {
        img = preprocess_image(rgb, options.size, options.square_ok, cw, ch);
      } catch (const Error& e) {
        throw BadImage(path, e.what());
      }
      out.warnings.insert(out.warnings.end(), decoder_warnings.begin(), decoder_warnings.end());
    } catch (const BadImage& e) {
      if (!options.skip_bad_images) throw;
      out.skipped.push_back({path, name, e.reason()});
      if (options.on_image) options.on_image();
      continue;
    }
    img.path = path;
    img.name = name;
    if (cw > 0) {
      const PixelMapping& m = img.to_original;
      const double own = static_cast<double>(m.crop_w) / m.crop_h;
      const double first = static_cast<double>(cw) / ch;
      if (std::fabs(own / first - 1.0) > 0.01) {
        char buf[256];
        std::snprintf(buf, sizeof buf, "%s: aspect ratio %.3f (%dx%d) differs from the first image's %.3f (%dx%d); "
                      "it is squashed to %dx%d (consistent_shape)",
                      img.name.c_str(), own, m.crop_w, m.crop_h, first, cw, ch, cw, ch);
        out.warnings.push_back(buf);
      }
    }
    if (options.keep_pixels) options.keep_pixels(img);
    out.images.push_back(std::move(img));
    if (options.on_image) options.on_image();
  }
  if (out.images.empty())
    throw Error("no usable images: all " + std::to_string(paths.size()) + " cannot be used: " +
                skipped_images_text(out.skipped));
  return out;
}

std::vector<PreprocessedImage> load_images(const std::vector<std::string>& paths, int size, bool consistent_shape,
                                           std::vector<std::string>* warnings, bool square_ok) {
  LoadImagesOptions options;
  options.size = size;
  options.consistent_shape = consistent_shape;
  options.square_ok = square_ok;
  LoadedImages loaded = load_images(paths, options);
  if (warnings) warnings->insert(warnings->end(), loaded.warnings.begin(), loaded.warnings.end());
  return std::move(loaded.images);
}

}  // namespace r3
