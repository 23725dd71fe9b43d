#pragma once
// What an image file is and how large it says it is, from its first bytes,
// before anything is decoded: the format by its signature (not the file
// name), the size from its header. Lets a decompression bomb be refused by
// name before a decoder allocates for it.
#include <cstdint>
#include <span>

namespace r3 {

enum class ImageFormat { Jpeg, Png, WebP, Bmp, Tiff };
const char* image_format_name(ImageFormat format);  // "JPEG", "PNG", ...

// Images larger than this are refused before decoding (PIL refuses above
// ~179 megapixels as a decompression bomb; 200 MP is a 16k x 12k photo).
inline constexpr int64_t kMaxImagePixels = 200'000'000;

struct ImageHeader {
  ImageFormat format = ImageFormat::Jpeg;
  int64_t width = 0, height = 0;  // as stored (before any EXIF orientation)
};

// The format and stored size. Throws r3::Error (no file name: the caller adds
// it) when the bytes start with no supported signature ("not a JPEG, PNG,
// WebP, BMP or TIFF file") or the header is cut off or inconsistent.
ImageHeader probe_image(std::span<const uint8_t> bytes);

// Throws r3::Error when width x height is over `max_pixels`, naming both.
void check_pixel_count(int64_t width, int64_t height, int64_t max_pixels);

}  // namespace r3
