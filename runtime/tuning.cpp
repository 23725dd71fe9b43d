#include "runtime/tuning.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "core/error.h"

namespace r3 {
namespace {

using json = nlohmann::json;

constexpr int kFormatVersion = 1;

// The whole file: {"format": 1, "devices": {device_key: {shape_class: {"config": str, "ms": x}}}}.
json read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return json::object();
  json j;
  try {
    j = json::parse(in);
  } catch (const std::exception& e) {
    throw Error("tuning table " + path + " is not valid JSON (" + e.what() + "); delete it or run `regist3r tune` again");
  }
  if (!j.is_object() || !j.contains("format") || j["format"] != kFormatVersion || !j.contains("devices") ||
      !j["devices"].is_object())
    throw Error("tuning table " + path + " is not a regist3r tuning table of format " + std::to_string(kFormatVersion) +
                " (expected {\"format\": 1, \"devices\": {...}}); delete it or run `regist3r tune` again");
  return j;
}

}  // namespace

int KernelConfig::get(const std::string& name, int fallback) const {
  auto it = knobs.find(name);
  return it == knobs.end() ? fallback : it->second;
}

std::string KernelConfig::str() const {
  std::string s;
  for (auto& [k, v] : knobs) s += (s.empty() ? "" : " ") + k + "=" + std::to_string(v);
  return s;
}

KernelConfig KernelConfig::parse(const std::string& text) {
  KernelConfig c;
  std::istringstream is(text);
  std::string item;
  while (is >> item) {
    const size_t eq = item.find('=');
    if (eq == 0 || eq == std::string::npos || eq + 1 == item.size())
      throw Error("kernel configuration '" + text + "': '" + item + "' is not name=integer");
    size_t used = 0;
    int v = 0;
    try {
      v = std::stoi(item.substr(eq + 1), &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != item.size() - eq - 1)
      throw Error("kernel configuration '" + text + "': '" + item + "' is not name=integer");
    c.knobs[item.substr(0, eq)] = v;
  }
  return c;
}

void TuningTable::open(const std::string& path, const std::string& device_key) {
  path_ = path;
  device_key_ = device_key;
  entries_.clear();
  dirty_ = false;
  if (path_.empty()) return;
  json j = read_file(path_);
  if (!j.contains("devices") || !j["devices"].contains(device_key_)) return;
  for (auto& [cls, e] : j["devices"][device_key_].items()) {
    if (!e.is_object() || !e.contains("config") || !e["config"].is_string())
      throw Error("tuning table " + path_ + ": entry '" + cls + "' of device '" + device_key_ +
                  "' has no \"config\" string");
    TunedEntry t;
    try {
      t.config = KernelConfig::parse(e["config"].get<std::string>());
    } catch (const Error& err) {
      throw Error("tuning table " + path_ + ": entry '" + cls + "': " + err.what());
    }
    if (e.contains("ms") && e["ms"].is_number()) t.ms = e["ms"].get<double>();
    entries_[cls] = t;
  }
}

const TunedEntry* TuningTable::find(const std::string& shape_class) const {
  auto it = entries_.find(shape_class);
  return it == entries_.end() ? nullptr : &it->second;
}

void TuningTable::set(const std::string& shape_class, const TunedEntry& entry) {
  entries_[shape_class] = entry;
  dirty_ = true;
}

void TuningTable::erase(const std::string& shape_class) { dirty_ |= entries_.erase(shape_class) > 0; }

void TuningTable::save() {
  if (path_.empty() || !dirty_) return;
  json j = read_file(path_);
  if (j.empty()) j = json{{"format", kFormatVersion}, {"devices", json::object()}};
  json dev = json::object();
  for (auto& [cls, e] : entries_) dev[cls] = json{{"config", e.config.str()}, {"ms", e.ms}};
  j["devices"][device_key_] = dev;
  std::error_code ec;
  std::filesystem::path p(path_);
  if (p.has_parent_path()) std::filesystem::create_directories(p.parent_path(), ec);
  const std::string tmp = path_ + ".tmp" + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw Error("cannot write the tuning table " + tmp);
    out << j.dump(1) << "\n";
    if (!out) {
      std::filesystem::remove(tmp, ec);
      throw Error("cannot write the tuning table " + tmp);
    }
  }
  std::filesystem::rename(tmp, p, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    throw Error("cannot replace the tuning table " + path_ + ": " + ec.message());
  }
  dirty_ = false;
}

}  // namespace r3
