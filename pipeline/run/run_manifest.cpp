#include "pipeline/run/run_manifest.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "pipeline/run/file_digest.h"

namespace r3 {
namespace fs = std::filesystem;
using nlohmann::ordered_json;

ManifestFile describe_file(const std::string& path, const std::string& name) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    // A folder (a Hugging Face checkpoint): every file in it, by relative path.
    std::vector<std::string> files;
    for (fs::recursive_directory_iterator it(path, ec), end; !ec && it != end; it.increment(ec))
      if (it->is_regular_file()) files.push_back(fs::relative(it->path(), path).generic_string());
    if (ec) throw Error(path + ": " + ec.message());
    std::sort(files.begin(), files.end());
    std::string listing;
    uint64_t total = 0;
    for (const auto& f : files) {
      const ManifestFile one = describe_file((fs::path(path) / f).string(), f);
      total += one.size;
      listing += f + " " + std::to_string(one.size) + " " + one.sha256 + "\n";
    }
    return ManifestFile{name, path, total,
                        sha256_hex(std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(listing.data()), listing.size()))};
  }
  const auto size = fs::file_size(path, ec);
  if (ec) throw Error(path + ": " + ec.message());
  return ManifestFile{name, path, uint64_t(size), sha256_file_hex(path)};
}

ManifestFile describe_image_file(const std::string& path) {
  return describe_file(path, fs::path(path).filename().string());
}

namespace {

ordered_json file_json(const ManifestFile& f) {
  return ordered_json{{"name", f.name}, {"path", f.path}, {"size", f.size}, {"sha256", f.sha256}};
}

const ordered_json& member(const ordered_json& j, const std::string& key, const std::string& where,
                           const std::string& source) {
  if (!j.is_object() || !j.contains(key)) throw Error(source + ": " + where + " has no key '" + key + "'");
  return j.at(key);
}

std::string text_member(const ordered_json& j, const std::string& key, const std::string& where,
                        const std::string& source) {
  const auto& v = member(j, key, where, source);
  if (!v.is_string()) throw Error(source + ": " + where + "." + key + " must be a string");
  return v.get<std::string>();
}

std::vector<ManifestFile> files_json(const ordered_json& root, const std::string& key, const std::string& source) {
  const auto& list = member(root, key, "the manifest", source);
  if (!list.is_array()) throw Error(source + ": '" + key + "' must be a list");
  std::vector<ManifestFile> out;
  for (size_t i = 0; i < list.size(); ++i) {
    const std::string where = key + "[" + std::to_string(i) + "]";
    const auto& e = list[i];
    ManifestFile f;
    f.name = text_member(e, "name", where, source);
    f.path = text_member(e, "path", where, source);
    f.sha256 = text_member(e, "sha256", where, source);
    const auto& size = member(e, "size", where, source);
    if (!size.is_number_unsigned()) throw Error(source + ": " + where + ".size must be a byte count");
    f.size = size.get<uint64_t>();
    if (f.sha256.size() != 64) throw Error(source + ": " + where + ".sha256 is not a SHA-256 digest");
    out.push_back(std::move(f));
  }
  return out;
}

}  // namespace

std::string manifest_json(const RunManifest& m) {
  ordered_json root;
  root["format"] = "regist3r-vk run manifest";
  root["format_version"] = m.format_version;
  root["images"] = ordered_json::array();
  for (const auto& f : m.images) root["images"].push_back(file_json(f));
  root["checkpoints"] = ordered_json::array();
  for (const auto& f : m.checkpoints) root["checkpoints"].push_back(file_json(f));
  root["settings"] = ordered_json::object();
  for (const auto& [k, v] : m.settings) root["settings"][k] = v;
  return root.dump(1) + "\n";
}

RunManifest parse_manifest(const std::string& text, const std::string& source) {
  ordered_json root;
  try {
    root = ordered_json::parse(text);
  } catch (const std::exception& e) {
    throw Error(source + ": not a run manifest (" + e.what() + ")");
  }
  if (!root.is_object() || root.value("format", std::string()) != "regist3r-vk run manifest")
    throw Error(source + ": not a regist3r-vk run manifest");
  RunManifest m;
  const auto& version = member(root, "format_version", "the manifest", source);
  if (!version.is_number_integer() || version.get<int>() != RunManifest::kFormatVersion)
    throw Error(source + ": manifest format version " + version.dump() + ", this build reads version " +
                std::to_string(RunManifest::kFormatVersion));
  m.images = files_json(root, "images", source);
  m.checkpoints = files_json(root, "checkpoints", source);
  const auto& settings = member(root, "settings", "the manifest", source);
  if (!settings.is_object()) throw Error(source + ": 'settings' must be an object");
  for (auto it = settings.begin(); it != settings.end(); ++it) {
    if (!it.value().is_string()) throw Error(source + ": settings." + it.key() + " must be a string");
    m.settings[it.key()] = it.value().get<std::string>();
  }
  return m;
}

void write_manifest(const std::string& path, const RunManifest& m) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw Error(tmp + ": cannot be written (" + std::strerror(errno) + ")");
    out << manifest_json(m);
    out.flush();
    if (!out) throw Error(tmp + ": write failed (disk full?)");
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) throw Error(path + ": cannot be written (" + ec.message() + ")");
}

RunManifest read_manifest(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot be read (" + std::strerror(errno) + ")");
  const std::string text{std::istreambuf_iterator<char>(in), {}};
  return parse_manifest(text, path);
}

namespace {

std::string bytes_text(uint64_t n) { return std::to_string(n) + " bytes"; }

void file_differences(const std::vector<ManifestFile>& was, const std::vector<ManifestFile>& now, bool images,
                      std::vector<std::string>& out) {
  const char* what = images ? "images" : "checkpoints";
  if (images && was.size() != now.size())
    out.push_back(std::string(what) + ": " + std::to_string(was.size()) + " in the partial run, " +
                  std::to_string(now.size()) + " now");
  auto label = [&](size_t i, const ManifestFile& f) {
    return images ? "image " + std::to_string(i) + " (" + f.name + ")" : "checkpoint " + f.name;
  };
  if (images) {
    for (size_t i = 0; i < std::min(was.size(), now.size()); ++i) {
      const auto &a = was[i], &b = now[i];
      if (a.name != b.name)
        out.push_back("image " + std::to_string(i) + ": " + a.name + " in the partial run, " + b.name + " now");
      else if (a.size != b.size)
        out.push_back(label(i, b) + ": " + bytes_text(a.size) + " in the partial run, " + bytes_text(b.size) + " now");
      else if (a.sha256 != b.sha256)
        out.push_back(label(i, b) + ": its contents changed (same size, another SHA-256)");
    }
    return;
  }
  // Checkpoints by role.
  std::map<std::string, const ManifestFile*> by_role;
  for (const auto& f : was) by_role[f.name] = &f;
  std::set<std::string> seen;
  for (const auto& b : now) {
    seen.insert(b.name);
    auto it = by_role.find(b.name);
    if (it == by_role.end()) {
      out.push_back(label(0, b) + ": given now (" + b.path + "), not in the partial run");
      continue;
    }
    const ManifestFile& a = *it->second;
    if (a.size != b.size || a.sha256 != b.sha256)
      out.push_back(label(0, b) + ": another file (" + a.path + ", " + bytes_text(a.size) + " in the partial run; " +
                    b.path + ", " + bytes_text(b.size) + " now)");
  }
  for (const auto& a : was)
    if (!seen.count(a.name)) out.push_back(label(0, a) + ": in the partial run (" + a.path + "), not given now");
}

}  // namespace

std::vector<std::string> manifest_differences(const RunManifest& was, const RunManifest& now) {
  std::vector<std::string> out;
  file_differences(was.images, now.images, true, out);
  file_differences(was.checkpoints, now.checkpoints, false, out);
  std::set<std::string> keys;
  for (const auto& [k, v] : was.settings) keys.insert(k);
  for (const auto& [k, v] : now.settings) keys.insert(k);
  for (const auto& k : keys) {
    auto a = was.settings.find(k), b = now.settings.find(k);
    const std::string va = a == was.settings.end() ? "(unset)" : a->second;
    const std::string vb = b == now.settings.end() ? "(unset)" : b->second;
    if (va != vb) out.push_back("setting " + k + ": " + va + " in the partial run, " + vb + " now");
  }
  return out;
}

}  // namespace r3
