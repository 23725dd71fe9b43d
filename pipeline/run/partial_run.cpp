#include "pipeline/run/partial_run.h"

#include <unistd.h>

#include <filesystem>

#include "core/error.h"
#include "core/invalid_setting.h"
#include "pipeline/run/image_result_store.h"

namespace r3 {
namespace fs = std::filesystem;

namespace {

std::string partial_of(const std::string& output) { return fs::absolute(output).string() + ".partial"; }

}  // namespace

bool PartialRun::holds_results(const std::string& folder) {
  std::error_code ec;
  return fs::exists(fs::path(folder) / kRunManifestFile, ec) &&
         ImageResultStore::holds_complete_records((fs::path(folder) / kResultStoreFile).string());
}

PartialRun PartialRun::start(const std::string& output, const RunManifest& manifest, bool discard_interrupted) {
  const std::string folder = partial_of(output);
  std::error_code ec;
  if (fs::exists(folder, ec)) {
    if (holds_results(folder) && !discard_interrupted)
      throw InvalidSetting("resume", folder + " holds an interrupted run: continue it with --resume (the same "
                                              "command), or discard it and start afresh with --overwrite");
    fs::remove_all(folder, ec);
    if (ec) throw Error(folder + ": cannot be removed (" + ec.message() + ")");
  }
  fs::create_directories(folder, ec);
  if (ec) throw Error(folder + ": cannot be created (" + ec.message() + ")");
  try {
    write_manifest((fs::path(folder) / kRunManifestFile).string(), manifest);
  } catch (...) {
    fs::remove_all(folder, ec);
    throw;
  }
  return PartialRun(output, folder, false);
}

PartialRun PartialRun::resume(const std::string& output, const RunManifest& manifest) {
  const std::string folder = partial_of(output);
  std::error_code ec;
  if (!fs::is_directory(folder, ec))
    throw InvalidSetting("resume", "nothing to resume: " + folder + " does not exist (run without --resume)");
  const std::string manifest_path = (fs::path(folder) / kRunManifestFile).string();
  if (!fs::exists(manifest_path, ec))
    throw InvalidSetting("resume", "nothing to resume: " + folder + " has no " + kRunManifestFile +
                                       " (run without --resume to start afresh)");
  const RunManifest was = read_manifest(manifest_path);
  const std::vector<std::string> differences = manifest_differences(was, manifest);
  if (!differences.empty()) {
    std::string text;
    for (const auto& d : differences) text += "; " + d;
    throw InvalidSetting("resume", "the interrupted run in " + folder + " was made from other inputs" + text +
                                       " (run the same command, or start afresh with --overwrite)");
  }
  return PartialRun(output, folder, true);
}

void PartialRun::finish() {
  std::error_code ec;
  for (const char* f : {kResultStoreFile, kPixelStoreFile, kAffinityFile, kRunManifestFile}) {
    fs::remove(fs::path(folder_) / f, ec);
    if (ec) throw Error((fs::path(folder_) / f).string() + ": cannot be removed (" + ec.message() + ")");
  }
  replace_folder(folder_, fs::absolute(output_).string());
}

bool PartialRun::keep_after_failure() {
  if (holds_results(folder_)) return true;
  std::error_code ec;
  fs::remove_all(folder_, ec);
  return false;
}

void replace_folder(const std::string& from, const std::string& to) {
  fs::path old;
  std::error_code ec;
  if (fs::exists(to, ec)) {
    old = to + ".old-" + std::to_string(::getpid());
    fs::rename(to, old, ec);
    if (ec) throw Error(to + ": cannot be replaced (" + ec.message() + ")");
  }
  fs::rename(from, to, ec);
  if (ec) throw Error(from + ": cannot be renamed to " + to + " (" + ec.message() + ")");
  if (!old.empty()) fs::remove_all(old, ec);
}

}  // namespace r3
