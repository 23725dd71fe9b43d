#pragma once
// JPEG decoding through libjpeg-turbo with its warnings heard: the ones that
// mean the pixel data is incomplete or damaged ("Premature end of JPEG file",
// "Corrupt JPEG data: bad Huffman code", ...) fail the decode, where libjpeg
// would fill the rest with grey and go on; the others come back as warnings.
// The pixels are those of OpenCV's imdecode (the decoder before this one,
// same library and settings: islow DCT, fancy upsampling, gray replicated to
// RGB), with the EXIF orientation applied.
#include <cstdint>
#include <span>

#include "pipeline/image/decoded_image.h"
#include "pipeline/image/image_probe.h"

namespace r3 {

// Throws r3::Error (no file name: the caller adds it) for a truncated,
// corrupt or unsupported JPEG, or one over `max_pixels`.
DecodedImage decode_jpeg(std::span<const uint8_t> bytes, int64_t max_pixels = kMaxImagePixels);

}  // namespace r3
