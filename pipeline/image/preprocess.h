#pragma once
// The official `load_images` (dust3r/utils/image.py):
// decode, resize the long side to `size` (512 mode) or the short side to 224
// (224 mode) with PIL's exact Lanczos/bicubic, centre-crop to multiples of 16
// (512 mode, square -> 4:3) or to 224x224, optionally squash every later image
// to the first one's size (consistent_shape), and convert to the network input.
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

namespace r3 {

// How a processed pixel relates to the original (EXIF-oriented) image. Pixel
// coordinates use integer pixel centres (the convention of the pipeline's
// intrinsics, pp = (W/2, H/2)); each resize maps centres as PIL does,
// x_in + 0.5 = (x_out + 0.5) * in / out.
struct PixelMapping {
  int orig_w = 0, orig_h = 0;        // decoded image, after the EXIF orientation
  int resized_w = 0, resized_h = 0;  // after the first (Lanczos/bicubic) resize
  int crop_x = 0, crop_y = 0;        // crop box origin on the resized image
  int crop_w = 0, crop_h = 0;        // crop box size
  int final_w = 0, final_h = 0;      // processed size (differs from crop only with consistent_shape)

  // original = scale .* processed + offset (per axis), for pixel centres.
  Eigen::Vector2d scale() const;
  Eigen::Vector2d offset() const;
  Eigen::Vector2d to_original(const Eigen::Vector2d& processed_px) const {
    return scale().cwiseProduct(processed_px) + offset();
  }
};

struct PreprocessedImage {
  std::string path;           // as given
  std::string name;           // file name (no folder)
  cv::Mat rgb;                // CV_8UC3, RGB order, height x width
  std::vector<float> chw;     // [3, height, width]: ((u8 / 255.f) - 0.5f) * 2.f
  int width = 0, height = 0;  // true_shape = (height, width)
  PixelMapping to_original;
};

// The first resize's output size (W, H) for an image of orig_w x orig_h, and the
// crop box on it, exactly as the official code (Python round-half-even sizes).
struct ResizeCropPlan {
  int resized_w = 0, resized_h = 0;
  bool lanczos = false;  // false: bicubic (upscale or same long side)
  int crop_x = 0, crop_y = 0, crop_w = 0, crop_h = 0;
};
ResizeCropPlan plan_resize_crop(int orig_w, int orig_h, int size, bool square_ok = false);

// Preprocesses one already decoded RGB image (CV_8UC3). `consistent_wh`, if
// given (both > 0), is the size every image after the first is squashed to.
PreprocessedImage preprocess_image(const cv::Mat& rgb, int size, bool square_ok = false,
                                   int consistent_w = 0, int consistent_h = 0);

// How load_images reads a set of images.
struct LoadImagesOptions {
  int size = 512;                 // 224 (square crops) or anything else (long side = size, multiples of 16)
  bool consistent_shape = true;   // every image after the first resized to the first one's processed size
  bool square_ok = false;
  // A file that cannot be used (BadImage: unreadable, not an image, truncated,
  // corrupt, too large, too small to crop) is left out and listed in
  // LoadedImages::skipped instead of failing the load.
  bool skip_bad_images = false;
  std::function<void()> on_image;  // called after each file (progress)
  // Called with each usable image before it is kept: it may move the pixels
  // elsewhere (a memory-mapped store) and leave views behind, so that a
  // thousand images are not all in memory at once.
  std::function<void(PreprocessedImage&)> keep_pixels;
};

struct SkippedImage {
  std::string path, name;  // as given; file name
  std::string reason;      // why it cannot be used
};

struct LoadedImages {
  std::vector<PreprocessedImage> images;  // in input order, the skipped ones left out
  std::vector<std::string> warnings;      // aspect-ratio squashes, decoder warnings; each names its image
  std::vector<SkippedImage> skipped;      // only with skip_bad_images
};

// "a.jpg: image file is truncated (...); b.png: ..." naming at most `named` of
// them, then "and N more".
std::string skipped_images_text(const std::vector<SkippedImage>& skipped, size_t named = 5);

// load_images(paths, size, consistent_shape): decodes each path (read_image_rgb)
// and preprocesses it in order. With consistent_shape every image after the
// first is resized (PIL bicubic) to the first one's processed size; a warning
// naming the image is given when its aspect ratio differs from the first's.
// Throws BadImage naming the file on a decode failure or an image too small or
// too elongated to give a non-empty crop (unless skip_bad_images), and
// r3::Error when no image is left.
LoadedImages load_images(const std::vector<std::string>& paths, const LoadImagesOptions& options);

// The same with the warnings appended to `warnings` and no skipping.
std::vector<PreprocessedImage> load_images(const std::vector<std::string>& paths, int size,
                                           bool consistent_shape = true,
                                           std::vector<std::string>* warnings = nullptr,
                                           bool square_ok = false);

// The network input of an RGB uint8 image: float [3,H,W], ((u8/255.f)-0.5f)*2.f.
std::vector<float> rgb_to_network_input(const cv::Mat& rgb);

}  // namespace r3
