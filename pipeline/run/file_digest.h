#pragma once
// Content digests that bind a partial run to the exact bytes of its inputs.
#include <cstdint>
#include <span>
#include <string>

namespace r3 {

// SHA-256 of `bytes`, as 64 lower-case hex digits.
std::string sha256_hex(std::span<const uint8_t> bytes);

// SHA-256 of a file's contents, read in blocks (a checkpoint of gigabytes is not
// held in memory). Throws r3::Error naming the file when it cannot be read.
std::string sha256_file_hex(const std::string& path);

}  // namespace r3
