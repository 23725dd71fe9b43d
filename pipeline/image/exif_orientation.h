#pragma once
// EXIF orientation (tag 0x0112 of the first image file directory), applied to
// the decoded pixels as PIL.ImageOps.exif_transpose (and OpenCV's imread) do.
#include <cstdint>
#include <span>

#include <opencv2/core.hpp>

namespace r3 {

// The orientation (1..8) stored in a TIFF-structured EXIF block (starting at
// its "II*\0" / "MM\0*" header: a JPEG APP1 segment after "Exif\0\0", a PNG
// eXIf chunk). 1 (as stored) when the block is malformed, lacks the tag or
// holds a value outside 1..8: a damaged EXIF block never fails a decode.
int exif_orientation(std::span<const uint8_t> tiff);

// `image` turned upright for `orientation` (1..8; anything else: unchanged).
cv::Mat apply_exif_orientation(const cv::Mat& image, int orientation);

}  // namespace r3
