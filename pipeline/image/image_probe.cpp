#include "pipeline/image/image_probe.h"

#include <cstdio>
#include <cstring>
#include <string>

#include "core/error.h"

namespace r3 {
namespace {

uint32_t be16(const uint8_t* p) { return uint32_t(p[0]) << 8 | p[1]; }
uint32_t be32(const uint8_t* p) { return be16(p) << 16 | be16(p + 2); }
uint32_t le16(const uint8_t* p) { return uint32_t(p[1]) << 8 | p[0]; }
uint32_t le32(const uint8_t* p) { return le16(p + 2) << 16 | le16(p); }
uint32_t le24(const uint8_t* p) { return uint32_t(p[2]) << 16 | le16(p); }

bool starts_with(std::span<const uint8_t> b, const char* sig, size_t n) {
  return b.size() >= n && std::memcmp(b.data(), sig, n) == 0;
}

[[noreturn]] void cut_off(const char* format) { throw Error(std::string(format) + " header is cut off"); }

// JPEG: walk the marker segments up to the first start-of-frame.
ImageHeader probe_jpeg(std::span<const uint8_t> b) {
  size_t at = 2;  // after SOI
  for (;;) {
    if (at >= b.size()) cut_off("JPEG");
    if (b[at] != 0xFF) throw Error("corrupt JPEG header (no marker at byte " + std::to_string(at) + ")");
    while (at < b.size() && b[at] == 0xFF) ++at;  // fill bytes
    if (at >= b.size()) cut_off("JPEG");
    const uint8_t marker = b[at++];
    if (marker == 0xD8 || marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) continue;  // no length
    if (marker == 0xD9 || marker == 0xDA) throw Error("corrupt JPEG header (no frame header before the image data)");
    if (at + 2 > b.size()) cut_off("JPEG");
    const uint32_t length = be16(&b[at]);
    if (length < 2) throw Error("corrupt JPEG header (marker segment length " + std::to_string(length) + ")");
    const bool frame = marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
    if (frame) {
      if (length < 8 || at + 7 > b.size()) cut_off("JPEG");
      ImageHeader h{ImageFormat::Jpeg, be16(&b[at + 5]), be16(&b[at + 3])};
      if (h.width == 0 || h.height == 0)
        throw Error("JPEG frame header gives a size of " + std::to_string(h.width) + "x" + std::to_string(h.height));
      return h;
    }
    at += length;
  }
}

ImageHeader probe_png(std::span<const uint8_t> b) {
  if (b.size() < 8 + 8 + 13) cut_off("PNG");
  if (std::memcmp(&b[12], "IHDR", 4) != 0 || be32(&b[8]) != 13) throw Error("corrupt PNG header (IHDR is not the first chunk)");
  ImageHeader h{ImageFormat::Png, be32(&b[16]), be32(&b[20])};
  if (h.width == 0 || h.height == 0 || h.width > 0x7fffffff || h.height > 0x7fffffff)
    throw Error("PNG header gives a size of " + std::to_string(h.width) + "x" + std::to_string(h.height));
  return h;
}

// WebP: RIFF container, first chunk VP8 (lossy), VP8L (lossless) or VP8X (extended).
ImageHeader probe_webp(std::span<const uint8_t> b) {
  if (b.size() < 30) cut_off("WebP");
  const uint8_t* c = &b[12];
  ImageHeader h{ImageFormat::WebP, 0, 0};
  if (std::memcmp(c, "VP8 ", 4) == 0) {
    if (c[11] != 0x9D || c[12] != 0x01 || c[13] != 0x2A) throw Error("corrupt WebP header (no VP8 start code)");
    h.width = le16(&c[14]) & 0x3FFF;
    h.height = le16(&c[16]) & 0x3FFF;
  } else if (std::memcmp(c, "VP8L", 4) == 0) {
    if (c[8] != 0x2F) throw Error("corrupt WebP header (no VP8L signature)");
    const uint32_t bits = le32(&c[9]);
    h.width = (bits & 0x3FFF) + 1;
    h.height = ((bits >> 14) & 0x3FFF) + 1;
  } else if (std::memcmp(c, "VP8X", 4) == 0) {
    h.width = int64_t(le24(&c[12])) + 1;
    h.height = int64_t(le24(&c[15])) + 1;
  } else {
    throw Error("corrupt WebP header (unknown first chunk)");
  }
  if (h.width == 0 || h.height == 0) throw Error("WebP header gives a size of 0");
  return h;
}

ImageHeader probe_bmp(std::span<const uint8_t> b) {
  if (b.size() < 26) cut_off("BMP");
  const uint32_t dib = le32(&b[14]);
  ImageHeader h{ImageFormat::Bmp, 0, 0};
  if (dib == 12) {  // OS/2 BITMAPCOREHEADER: 16-bit sizes
    h.width = le16(&b[18]);
    h.height = le16(&b[20]);
  } else if (dib >= 40) {
    h.width = int32_t(le32(&b[18]));
    h.height = int32_t(le32(&b[22]));
    if (h.height < 0) h.height = -h.height;  // top-down rows
  } else {
    throw Error("corrupt BMP header (DIB header size " + std::to_string(dib) + ")");
  }
  if (h.width <= 0 || h.height <= 0)
    throw Error("BMP header gives a size of " + std::to_string(h.width) + "x" + std::to_string(h.height));
  return h;
}

// TIFF: ImageWidth (256) and ImageLength (257) of the first image file directory.
ImageHeader probe_tiff(std::span<const uint8_t> b) {
  if (b.size() < 8) cut_off("TIFF");
  const bool le = b[0] == 'I';
  auto u16 = [&](size_t at) { return le ? le16(&b[at]) : be16(&b[at]); };
  auto u32 = [&](size_t at) { return le ? le32(&b[at]) : be32(&b[at]); };
  const size_t ifd = u32(4);
  if (ifd < 8 || ifd + 2 > b.size()) cut_off("TIFF");
  const size_t entries = u16(ifd);
  if (ifd + 2 + 12 * entries > b.size()) cut_off("TIFF");
  ImageHeader h{ImageFormat::Tiff, 0, 0};
  for (size_t i = 0; i < entries; ++i) {
    const size_t e = ifd + 2 + 12 * i;
    const uint32_t tag = u16(e), type = u16(e + 2);
    if (tag != 256 && tag != 257) continue;
    const int64_t v = type == 3 ? u16(e + 8) : type == 4 ? int64_t(u32(e + 8)) : -1;  // SHORT or LONG
    if (v < 0) throw Error("corrupt TIFF header (image size tag of type " + std::to_string(type) + ")");
    (tag == 256 ? h.width : h.height) = v;
  }
  if (h.width == 0 || h.height == 0) throw Error("TIFF header gives no image size");
  return h;
}

}  // namespace

const char* image_format_name(ImageFormat f) {
  switch (f) {
    case ImageFormat::Jpeg: return "JPEG";
    case ImageFormat::Png: return "PNG";
    case ImageFormat::WebP: return "WebP";
    case ImageFormat::Bmp: return "BMP";
    case ImageFormat::Tiff: return "TIFF";
  }
  return "?";
}

ImageHeader probe_image(std::span<const uint8_t> b) {
  if (b.empty()) throw Error("empty file");
  if (starts_with(b, "\xFF\xD8\xFF", 3)) return probe_jpeg(b);
  if (starts_with(b, "\x89PNG\r\n\x1A\n", 8)) return probe_png(b);
  if (starts_with(b, "RIFF", 4) && b.size() >= 12 && std::memcmp(&b[8], "WEBP", 4) == 0) return probe_webp(b);
  if (starts_with(b, "BM", 2)) return probe_bmp(b);
  if (starts_with(b, "II*\0", 4) || starts_with(b, "MM\0*", 4)) return probe_tiff(b);
  throw Error("not a JPEG, PNG, WebP, BMP or TIFF file");
}

void check_pixel_count(int64_t width, int64_t height, int64_t max_pixels) {
  if (width > 0 && height > 0 && width <= max_pixels / height) return;
  char buf[160];
  std::snprintf(buf, sizeof buf, "%lldx%lld pixels (%.0f megapixels) is over the limit of %.0f megapixels",
                static_cast<long long>(width), static_cast<long long>(height), double(width) * double(height) / 1e6,
                double(max_pixels) / 1e6);
  throw Error(buf);
}

}  // namespace r3
