#pragma once
// Per-driver kernel tuning. The fastest register tiles and kernel variants
// differ between drivers (Mesa 25's lavapipe runs the tiles tuned on Mesa 22.3
// at half speed) and between GPUs, so the configuration of the GEMM, the
// convolution and the attention kernels is chosen by measurement per
// (device, driver version, shape class) and kept in a small JSON file beside
// the pipeline cache. Without an entry a kernel uses its built-in default;
// `regist3r tune` (or REGIST3R_TUNE=1, which measures missing classes on first
// use) fills the table, and an entry edited by hand overrides the default.
#include <map>
#include <string>

namespace r3 {

// A kernel configuration: named integer knobs, written "tm=24 tn=16 il=1".
struct KernelConfig {
  std::map<std::string, int> knobs;

  KernelConfig& set(const std::string& name, int value) {
    knobs[name] = value;
    return *this;
  }
  int get(const std::string& name, int fallback) const;
  std::string str() const;
  // Parses str()'s format; throws r3::Error naming the text.
  static KernelConfig parse(const std::string& text);
  bool operator==(const KernelConfig& o) const { return knobs == o.knobs; }
};

struct TunedEntry {
  KernelConfig config;
  double ms = 0;  // the measured time of the chosen configuration (0: set by hand)
};

enum class TuneMode {
  Cached,      // table entries where present, built-in defaults elsewhere
  OnFirstUse,  // as Cached, but a shape class without an entry is measured the first time it is recorded
};

class TuningTable {
 public:
  // Loads the entries of `device_key` from `path` (empty: in memory only). A
  // missing file is an empty table; a file that is not a tuning table is an
  // r3::Error naming it.
  void open(const std::string& path, const std::string& device_key);
  const TunedEntry* find(const std::string& shape_class) const;
  void set(const std::string& shape_class, const TunedEntry& entry);
  void erase(const std::string& shape_class);
  // Writes the file (write-then-rename), keeping other devices' entries as the
  // file has them now. Nothing to do without a path or without changes.
  void save();

  const std::string& path() const { return path_; }
  const std::string& device_key() const { return device_key_; }
  const std::map<std::string, TunedEntry>& entries() const { return entries_; }

  TuneMode mode = TuneMode::Cached;

 private:
  std::string path_, device_key_;
  std::map<std::string, TunedEntry> entries_;
  bool dirty_ = false;
};

}  // namespace r3
