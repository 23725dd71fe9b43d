#include "pipeline/image/exif_orientation.h"

#include <cstring>

namespace r3 {

int exif_orientation(std::span<const uint8_t> t) {
  if (t.size() < 8) return 1;
  bool le;
  if (std::memcmp(t.data(), "II*\0", 4) == 0)
    le = true;
  else if (std::memcmp(t.data(), "MM\0*", 4) == 0)
    le = false;
  else
    return 1;
  auto u16 = [&](size_t at) -> uint32_t { return le ? t[at] | t[at + 1] << 8 : t[at] << 8 | t[at + 1]; };
  auto u32 = [&](size_t at) -> uint32_t { return le ? u16(at) | u16(at + 2) << 16 : u16(at) << 16 | u16(at + 2); };
  const size_t ifd = u32(4);
  if (ifd < 8 || ifd + 2 > t.size()) return 1;
  const size_t entries = u16(ifd);
  for (size_t i = 0; i < entries; ++i) {
    const size_t e = ifd + 2 + 12 * i;
    if (e + 12 > t.size()) return 1;
    if (u16(e) != 0x0112) continue;
    if (u16(e + 2) != 3) return 1;  // SHORT
    const uint32_t v = u16(e + 8);
    return v >= 1 && v <= 8 ? int(v) : 1;
  }
  return 1;
}

cv::Mat apply_exif_orientation(const cv::Mat& image, int orientation) {
  cv::Mat out;
  switch (orientation) {
    case 2: cv::flip(image, out, 1); break;   // mirrored left-right
    case 3: cv::flip(image, out, -1); break;  // rotated 180
    case 4: cv::flip(image, out, 0); break;   // mirrored top-bottom
    case 5: cv::transpose(image, out); break;
    case 6:                                   // rotated 90 clockwise to be upright
      cv::transpose(image, out);
      cv::flip(out, out, 1);
      break;
    case 7:
      cv::transpose(image, out);
      cv::flip(out, out, -1);
      break;
    case 8:                                   // rotated 90 counter-clockwise
      cv::transpose(image, out);
      cv::flip(out, out, 0);
      break;
    default: return image;
  }
  return out;
}

}  // namespace r3
