#pragma once
// Writes a reconstruction into an output folder:
//   scene.safetensors  pts3d [N,H,W,3] (world = root camera frame), conf [N,H,W],
//                      parent [N] int32 (-1 root), depth [N] int32,
//                      world_from_cam [N,4,4] f32 (NaN where PnP failed), focal [1],
//                      pnp_ok [N] uint8; metadata: image names, settings, PnP failures,
//                      skipped_images (left out by skip_bad_images: name, reason)
//   points.ply         coloured points with raw conf > min_conf (optionally subsampled)
//   cameras.json       intrinsics, world_from_cam and the processed->original pixel map
//                      (images whose PnP failed are left out and listed in scene metadata)
//   sparse/0/          COLMAP model, text and binary, of the registered images
//   images/            the processed images the COLMAP model, transforms.json and
//                      viewer.html refer to (written with any of those three)
//   scene.glb          binary glTF: the point cloud and the cameras' frusta (export_glb.h)
//   transforms.json    nerfstudio / instant-ngp cameras (export_transforms_json.h)
//   viewer.html        the self-contained browser viewer (export_viewer.h)
// OutputOptions::exports says which of these are written; scene.safetensors
// always is (it is the reconstruction itself; the others derive from it).
// Everything is written to DIR.partial and renamed to DIR at the end, so an
// interrupted run never leaves a folder that looks complete. An existing DIR
// is refused unless `overwrite`.
#include <map>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "core/host_tensor.h"
#include "pipeline/export/export_viewer.h"
#include "pipeline/geometry/camera.h"
#include "pipeline/reconstruction.h"

namespace r3 {

// The outputs besides scene.safetensors, by their names in an export list.
enum class OutputFormat { Ply, Colmap, Json, Glb, Transforms, Viewer };
const char* output_format_name(OutputFormat format);  // "ply", "colmap", "json", "glb", "transforms", "viewer"
std::set<OutputFormat> all_output_formats();
// "ply,glb" (comma-separated names, any order) or "all". Throws InvalidSetting of
// "exports" naming the value that is not an output, or an empty list.
std::set<OutputFormat> parse_output_formats(const std::string& list);

struct OutputOptions {
  double min_conf = 6.0;
  size_t max_points = 0;  // 0: all
  bool overwrite = false;
  std::map<std::string, std::string> settings;  // recorded in scene.safetensors metadata
  std::set<OutputFormat> exports = all_output_formats();
  // Where the viewer's three.js is read from (export_viewer.h), and how many
  // points the viewer draws at most (a uniform subset of the exported cloud).
  std::string three_js_dir = default_three_js_dir();
  size_t viewer_max_points = kViewerMaxPoints;

  // Throws InvalidSetting naming a setting whose value cannot work (a viewer
  // without three.js is one: "exports").
  void check() const;
  // For a default export list: leaves the viewer out when three.js is not
  // installed and says so (the warning to print); "" when nothing changed.
  std::string skip_viewer_without_three_js();
};

// Holds at most one image's points at a time (plus per-image records and, with
// max_points or a viewer subset, the sorted indices of the chosen points): every
// file is streamed image by image (pipeline/exported_points.h). Throws
// r3::Error naming the file that cannot be written (full disk, read-only
// folder); nothing is left at `dir` then.
void write_reconstruction(const Reconstruction& rec, const std::string& dir, const OutputOptions& options);

// The same files written into an existing folder (a run's DIR.partial, which
// the caller renames when the run is complete: partial_run.h).
void write_reconstruction_files(const Reconstruction& rec, const std::string& folder, const OutputOptions& options);

// Pieces of scene.safetensors and the image names, for write_reconstruction
// and the tests that check it:
// the processed images' names (input stem + ".png", unique and COLMAP-safe);
std::vector<std::string> output_image_names(const Reconstruction& rec);
// the metadata (settings, image names, PnP failures, skipped images, large-scene fields);
std::map<std::string, std::string> scene_metadata(const Reconstruction& rec, const OutputOptions& options);
// the per-image records after pts3d and conf: parent, depth, keyframe,
// tree_root, world_from_cam, focal, pnp_ok (and the ensemble's);
std::vector<std::pair<std::string, HostTensor>> scene_record_tensors(const Reconstruction& rec);
// the processed->original map in the corner-origin convention of camera.h
// from preprocess's integer-centre PixelMapping (same scale; the offsets
// differ by half a pixel in each frame).
PixelToOriginal to_original_map(const PixelMapping& m);

// Fails early (before any work) when `dir` exists and overwrite is off, or its
// parent is missing: InvalidSetting of "overwrite" or "output" (the folder).
void check_output_dir(const std::string& dir, bool overwrite);

}  // namespace r3
