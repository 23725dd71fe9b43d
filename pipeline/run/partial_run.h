#pragma once
// The DIR.partial folder of a reconstruction while it runs: the run manifest
// (what the results depend on), the memory-mapped stores of per-image results
// and the affinity are kept there next to the exports being written, and the
// folder becomes DIR only once everything is in it. An interrupted run (killed,
// out of memory, a failed export) leaves DIR.partial behind; `reconstruct
// --resume` continues it when its manifest matches the new command's.
#include <string>

#include "pipeline/run/run_manifest.h"

namespace r3 {

// The run's own files inside DIR.partial (removed when it becomes DIR).
inline constexpr const char* kRunManifestFile = "run_manifest.json";
inline constexpr const char* kPixelStoreFile = "images.r3store";    // the processed images' colours
inline constexpr const char* kResultStoreFile = "results.r3store";  // features, pointmaps, confidences
inline constexpr const char* kAffinityFile = "affinity.r3aff";

class PartialRun {
 public:
  // A new run into `output`: DIR.partial is made and the manifest written. A
  // DIR.partial left by an interrupted run is refused (naming --resume) unless
  // `discard_interrupted`; one holding nothing to resume is replaced. Throws
  // r3::Error naming the folder when it cannot be made (read-only location)
  // or written (a full disk).
  static PartialRun start(const std::string& output, const RunManifest& manifest, bool discard_interrupted);
  // Continues the interrupted run in DIR.partial: refused when there is none,
  // it has no manifest, or the manifest differs from `manifest` (every
  // difference named, one sentence each).
  static PartialRun resume(const std::string& output, const RunManifest& manifest);

  const std::string& folder() const { return folder_; }  // DIR.partial
  const std::string& output() const { return output_; }  // DIR
  bool resumed() const { return resumed_; }
  // Whether DIR.partial holds results an interrupted run can continue from.
  static bool holds_results(const std::string& partial_folder);

  // Everything is written: the run's own files go and DIR.partial becomes DIR
  // (an existing DIR is replaced: the caller checked it may be).
  void finish();
  // After a failure: DIR.partial is kept when it holds results worth resuming
  // (returns true), and removed otherwise.
  bool keep_after_failure();

 private:
  PartialRun(std::string output, std::string folder, bool resumed)
      : output_(std::move(output)), folder_(std::move(folder)), resumed_(resumed) {}
  std::string output_, folder_;
  bool resumed_ = false;
};

// Moves folder `from` to `to`, replacing `to` if it exists (renamed aside
// first and removed after, so `to` is never missing a file it had).
void replace_folder(const std::string& from, const std::string& to);

}  // namespace r3
