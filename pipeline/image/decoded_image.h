#pragma once
// What a decoder gives back: the pixels and the decoder's non-fatal warnings.
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace r3 {

struct DecodedImage {
  cv::Mat rgb;                        // CV_8UC3, RGB order, EXIF orientation applied
  std::vector<std::string> warnings;  // e.g. "libpng: iCCP: known incorrect sRGB profile"
};

// The most warnings a decoder keeps per image (a damaged file can repeat one thousands of times).
inline constexpr size_t kMaxDecoderWarnings = 8;

}  // namespace r3
