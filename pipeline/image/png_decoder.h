#pragma once
// PNG decoding through libpng with its errors as errors and its warnings
// kept: a file that ends early, a critical chunk with a bad CRC or damaged
// compressed data fails the decode, naming libpng's reason; warnings about
// ancillary chunks ("iCCP: known incorrect sRGB profile") come back as
// warnings instead of going to stderr. The pixels are those of OpenCV's
// imdecode (the decoder before this one, with the same transformations:
// 16-bit to 8 by the high byte, alpha and transparency dropped, palette and
// gray expanded to RGB), with the orientation of an eXIf chunk applied.
#include <cstdint>
#include <span>

#include "pipeline/image/decoded_image.h"
#include "pipeline/image/image_probe.h"

namespace r3 {

// Throws r3::Error (no file name: the caller adds it) for a truncated,
// corrupt or unsupported PNG, or one over `max_pixels`.
DecodedImage decode_png(std::span<const uint8_t> bytes, int64_t max_pixels = kMaxImagePixels);

}  // namespace r3
