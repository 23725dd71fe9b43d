#include "model/checkpoint/safetensors.h"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/format.h"
#include "model/checkpoint/file_map.h"

namespace r3 {

SafetensorsFile SafetensorsFile::open(const std::string& path) {
  auto map = map_file(path);
  return parse(path, map, map->data, map->size);
}

SafetensorsFile SafetensorsFile::parse(const std::string& path, std::shared_ptr<const void> owner,
                                       const std::byte* bytes, size_t size) {
  if (size < 8) throw Error(path + ": not a safetensors file (shorter than its 8-byte header length)");
  uint64_t header_len = 0;
  for (int i = 7; i >= 0; --i) header_len = header_len << 8 | uint64_t(bytes[i]);
  if (header_len > size - 8 || header_len > (100u << 20))
    throw Error(path + ": safetensors header length " + std::to_string(header_len) + " exceeds the file size " +
                std::to_string(size));
  const char* hdr = reinterpret_cast<const char*>(bytes + 8);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(hdr, hdr + header_len);
  } catch (const std::exception& e) {
    throw Error(path + ": safetensors header is not valid JSON: " + e.what());
  }
  if (!j.is_object()) throw Error(path + ": safetensors header is not a JSON object");
  const std::byte* data = bytes + 8 + header_len;
  const uint64_t data_size = size - 8 - header_len;

  SafetensorsFile f;
  f.path = path;
  std::vector<std::pair<uint64_t, std::pair<uint64_t, std::string>>> ranges;
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& key = it.key();
    const auto& v = it.value();
    if (key == "__metadata__") {
      if (!v.is_object()) throw Error(path + ": __metadata__ is not an object");
      for (auto m = v.begin(); m != v.end(); ++m) {
        if (!m.value().is_string()) throw Error(path + ": __metadata__ value '" + m.key() + "' is not a string");
        f.metadata[m.key()] = m.value().get<std::string>();
      }
      continue;
    }
    auto bad = [&](const std::string& why) { return Error(path + ": tensor '" + key + "': " + why); };
    if (!v.is_object() || !v.contains("dtype") || !v.contains("shape") || !v.contains("data_offsets"))
      throw bad("needs dtype, shape and data_offsets");
    if (!v["dtype"].is_string()) throw bad("dtype is not a string");
    HostTensor t;
    if (!dtype_from_name(v["dtype"].get<std::string>(), &t.dtype))
      throw bad("unsupported dtype " + v["dtype"].get<std::string>());
    const auto& shape = v["shape"];
    if (!shape.is_array() || shape.size() > 16) throw bad("shape is not an array of at most 16 dims");
    uint64_t numel = 1;
    for (const auto& d : shape) {
      if (!d.is_number_unsigned()) throw bad("shape has a non-integer or negative dimension");
      uint64_t dim = d.get<uint64_t>();
      if (dim > (uint64_t(1) << 40) || (dim && numel > (uint64_t(1) << 48) / dim)) throw bad("absurd shape");
      numel *= dim;
      t.shape.push_back(int64_t(dim));
    }
    const auto& off = v["data_offsets"];
    if (!off.is_array() || off.size() != 2 || !off[0].is_number_unsigned() || !off[1].is_number_unsigned())
      throw bad("data_offsets is not [begin, end]");
    uint64_t b = off[0].get<uint64_t>(), e = off[1].get<uint64_t>();
    if (b > e || e > data_size)
      throw bad("data_offsets [" + std::to_string(b) + ", " + std::to_string(e) + ") outside the " +
                std::to_string(data_size) + "-byte data section");
    if (e - b != numel * dtype_size(t.dtype))
      throw bad("data_offsets hold " + std::to_string(e - b) + " bytes but shape " + t.shape_str() + " of " +
                dtype_name(t.dtype) + " needs " + std::to_string(numel * dtype_size(t.dtype)));
    t.data = data + b;
    t.nbytes = size_t(e - b);
    t.owner = owner;
    if (e > b) ranges.push_back({b, {e, key}});
    f.tensors.emplace(key, std::move(t));
  }
  std::sort(ranges.begin(), ranges.end());
  for (size_t i = 1; i < ranges.size(); ++i)
    if (ranges[i].first < ranges[i - 1].second.first)
      throw Error(path + ": tensors '" + ranges[i - 1].second.second + "' and '" + ranges[i].second.second +
                  "' overlap in the data section");
  return f;
}

const HostTensor& SafetensorsFile::at(const std::string& name) const {
  auto it = tensors.find(name);
  if (it == tensors.end()) throw Error(path + ": no tensor named '" + name + "'");
  return it->second;
}

namespace {

// The 8-byte length and the JSON header (padded with spaces to 8 bytes) of
// tensors of these dtypes and shapes, stored back to back in the given order.
std::string safetensors_header(const std::vector<StreamedTensor>& tensors,
                               const std::map<std::string, std::string>& metadata) {
  nlohmann::ordered_json j;
  if (!metadata.empty()) {
    nlohmann::ordered_json m = nlohmann::ordered_json::object();
    for (auto& [k, v] : metadata) m[k] = v;
    j["__metadata__"] = m;
  }
  uint64_t offset = 0;
  for (const StreamedTensor& t : tensors) {
    const uint64_t nbytes = uint64_t(shape_numel(t.shape)) * dtype_size(t.dtype);
    nlohmann::ordered_json e;
    e["dtype"] = dtype_name(t.dtype);
    e["shape"] = t.shape;
    e["data_offsets"] = {offset, offset + nbytes};
    j[t.name] = e;
    offset += nbytes;
  }
  std::string header = j.dump();
  while ((8 + header.size()) % 8) header.push_back(' ');
  std::string out(8, '\0');
  const uint64_t n = header.size();
  for (int i = 0; i < 8; ++i) out[size_t(i)] = char((n >> (8 * i)) & 0xff);
  return out + header;
}

}  // namespace

void write_safetensors(const std::string& path, const std::vector<std::pair<std::string, HostTensor>>& tensors,
                       const std::map<std::string, std::string>& metadata) {
  std::vector<StreamedTensor> streamed;
  for (auto& [name, t] : tensors) {
    if (size_t(t.numel()) * dtype_size(t.dtype) != t.nbytes)
      throw Error(path + ": tensor '" + name + "' has " + std::to_string(t.nbytes) + " bytes for shape " +
                  t.shape_str());
    const HostTensor* tensor = &t;
    streamed.push_back({name, t.dtype, t.shape, [tensor](const SafetensorsSink& sink) {
                          if (tensor->nbytes) sink(tensor->data, tensor->nbytes);
                        }});
  }
  write_safetensors_streamed(path, streamed, metadata);
}

void write_safetensors_streamed(const std::string& path, const std::vector<StreamedTensor>& tensors,
                                const std::map<std::string, std::string>& metadata) {
  const std::string header = safetensors_header(tensors, metadata);
  const std::string tmp = path + ".partial";
  try {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw Error(path + ": cannot write (" + std::strerror(errno) + ")");
    auto check = [&] {
      if (!out) throw Error(path + ": write failed (disk full?)");
    };
    out.write(header.data(), std::streamsize(header.size()));
    check();
    for (const StreamedTensor& t : tensors) {
      const uint64_t expected = uint64_t(shape_numel(t.shape)) * dtype_size(t.dtype);
      uint64_t written = 0;
      t.write([&](const void* bytes, size_t size) {
        written += size;
        if (written > expected)
          throw Error(path + ": tensor '" + t.name + "' was handed more than the " + std::to_string(expected) +
                      " bytes of its shape");
        out.write(static_cast<const char*>(bytes), std::streamsize(size));
        check();
      });
      if (written != expected)
        throw Error(path + ": tensor '" + t.name + "' was handed " + std::to_string(written) + " bytes, its shape holds " +
                    std::to_string(expected));
    }
    out.flush();
    check();
    out.close();
    if (out.fail()) throw Error(path + ": write failed (disk full?)");
  } catch (...) {
    std::remove(tmp.c_str());
    throw;
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::remove(tmp.c_str());
    throw Error(path + ": cannot rename the finished file into place: " + ec.message());
  }
}

}  // namespace r3
