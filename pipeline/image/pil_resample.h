#pragma once
// Resizing that reproduces PIL's Image.resize (libImaging/Resample.c) bit for
// bit on 8-bit images: separable convolution, horizontal pass first into a
// uint8 intermediate holding only the source rows the vertical pass reads,
// 22-bit fixed-point weights. DUSt3R's preprocessing depends on these exact
// values (the network sees different pixels otherwise), which cv::resize does not give.
#include <opencv2/core.hpp>

namespace r3 {

enum class ResampleFilter {
  Bicubic,  // a = -0.5, support 2 (PIL.Image.BICUBIC, the default of Image.resize)
  Lanczos,  // a = 3, support 3 (PIL.Image.LANCZOS)
};

// Resizes an 8-bit image with 1 to 4 interleaved channels to out_w x out_h.
// Like PIL, a pass whose size does not change is skipped, and a resize to the
// same size returns a copy. Throws r3::Error on an empty input, a non-8-bit
// type or a non-positive output size.
cv::Mat pil_resize(const cv::Mat& src, int out_w, int out_h, ResampleFilter filter);

}  // namespace r3
