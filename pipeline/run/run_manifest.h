#pragma once
// What a run's results depend on, written into DIR.partial when the run starts:
// the input images (in order: the order decides ties and the root), the
// checkpoints, and every setting that changes the result. `reconstruct
// --resume` continues a partial run only when its manifest matches the one the
// new command would write, and otherwise says what differs.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace r3 {

struct ManifestFile {
  std::string name;    // images: the file name; checkpoints: the role (dust3r, regist3r, ...)
  std::string path;    // as given (informative: a moved folder with the same bytes still resumes)
  uint64_t size = 0;   // bytes
  std::string sha256;  // of the contents
  bool operator==(const ManifestFile&) const = default;
};

struct RunManifest {
  static constexpr int kFormatVersion = 1;
  int format_version = kFormatVersion;
  std::vector<ManifestFile> images;
  std::vector<ManifestFile> checkpoints;
  std::map<std::string, std::string> settings;  // name -> value as text
};

// Describes `path`: its name (the file name for images, `role` for
// checkpoints), size and SHA-256. Throws r3::Error naming the file when it
// cannot be read.
ManifestFile describe_file(const std::string& path, const std::string& name);
ManifestFile describe_image_file(const std::string& path);

// The manifest as JSON text, and back. parse_manifest throws r3::Error naming
// `source` (the file it came from) and the key that is missing or malformed.
std::string manifest_json(const RunManifest& m);
RunManifest parse_manifest(const std::string& json_text, const std::string& source);

// Written atomically (a temporary file renamed over `path`), read back with
// the errors of parse_manifest.
void write_manifest(const std::string& path, const RunManifest& m);
RunManifest read_manifest(const std::string& path);

// Every difference between the manifest of a partial run and the one of the
// new command, one sentence each ("image 3 (b.jpg): its contents changed",
// "setting size: 512 in the partial run, 224 now"); empty when they match.
std::vector<std::string> manifest_differences(const RunManifest& partial, const RunManifest& now);

}  // namespace r3
