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
//   images/            the processed images the COLMAP model refers to
// Everything is written to DIR.partial and renamed to DIR at the end, so an
// interrupted run never leaves a folder that looks complete. An existing DIR
// is refused unless `overwrite`.
#include <map>
#include <string>

#include "pipeline/reconstruction.h"

namespace r3 {

struct OutputOptions {
  double min_conf = 6.0;
  size_t max_points = 0;  // 0: all
  bool overwrite = false;
  std::map<std::string, std::string> settings;  // recorded in scene.safetensors metadata

  // Throws InvalidSetting naming a setting whose value cannot work.
  void check() const;
};

void write_reconstruction(const Reconstruction& rec, const std::string& dir, const OutputOptions& options);

// Fails early (before any work) when `dir` exists and overwrite is off, or its
// parent is missing: InvalidSetting of "overwrite" or "output" (the folder).
void check_output_dir(const std::string& dir, bool overwrite);

}  // namespace r3
