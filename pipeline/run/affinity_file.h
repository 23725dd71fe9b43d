#pragma once
// The image affinity of a run, kept in its DIR.partial folder once computed:
// a resumed run reads it back instead of recomputing it from encoder features
// that registration has since released. Binary: "R3AFFIN1", the image count
// (uint64), then N*N float64 (column-major), all little-endian as written.
#include <optional>
#include <string>

#include <Eigen/Core>

namespace r3 {

// Written to a temporary file, flushed to disk and renamed over `path`, so a
// killed run leaves either the whole matrix or none. Throws r3::Error naming
// the file when it cannot be written (a full disk included).
void write_affinity_file(const std::string& path, const Eigen::MatrixXd& affinity);

// The matrix at `path`; nullopt when there is no such file. Throws r3::Error
// naming the file when it is not an affinity file, is truncated, or holds
// another number of images than `images`.
std::optional<Eigen::MatrixXd> read_affinity_file(const std::string& path, int64_t images);

}  // namespace r3
