#include "pipeline/export/export_ply.h"

#include <bit>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

#include "core/error.h"

namespace r3 {

static_assert(std::endian::native == std::endian::little, "PLY writer assumes a little-endian host");

void write_ply(const std::string& path, const PointCloud& cloud, bool with_confidence) {
  PlyWriter w(path, cloud.size(), with_confidence);
  w.add(cloud);
  w.close();
}

PlyWriter::PlyWriter(const std::string& path, size_t count, bool with_confidence)
    : path_(path), count_(count), with_confidence_(with_confidence), out_(path, std::ios::binary | std::ios::trunc) {
  if (!out_) throw Error("cannot open " + path + " for writing");
  std::ostringstream header;
  header << "ply\nformat binary_little_endian 1.0\ncomment regist3r-vk point cloud\n"
         << "element vertex " << count << "\n"
         << "property float x\nproperty float y\nproperty float z\n"
         << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (with_confidence) header << "property float confidence\n";
  header << "end_header\n";
  const std::string h = header.str();
  out_.write(h.data(), std::streamsize(h.size()));
  if (!out_) throw Error("write failed: " + path_);
}

void PlyWriter::add(const PointCloud& cloud) {
  const size_t n = cloud.size();
  if (cloud.rgb.size() != n || (with_confidence_ && cloud.conf.size() != n))
    throw Error("write_ply: point cloud arrays have different sizes (" + path_ + ")");
  if (written_ + n > count_)
    throw Error("write_ply: more than the " + std::to_string(count_) + " points of the header (" + path_ + ")");
  const size_t stride = 15 + (with_confidence_ ? 4 : 0);
  const size_t chunk = 1 << 16;
  for (size_t start = 0; start < n; start += chunk) {
    const size_t end = std::min(n, start + chunk);
    buf_.resize((end - start) * stride);
    char* o = buf_.data();
    for (size_t i = start; i < end; ++i) {
      std::memcpy(o, cloud.xyz[i].data(), 12);
      std::memcpy(o + 12, cloud.rgb[i].data(), 3);
      if (with_confidence_) std::memcpy(o + 15, &cloud.conf[i], 4);
      o += stride;
    }
    out_.write(buf_.data(), std::streamsize(buf_.size()));
    if (!out_) throw Error("write failed: " + path_);
  }
  written_ += n;
}

void PlyWriter::close() {
  if (written_ != count_)
    throw Error("write_ply: " + std::to_string(written_) + " points written, the header says " +
                std::to_string(count_) + " (" + path_ + ")");
  out_.close();
  if (!out_) throw Error("write failed: " + path_);
}

namespace {

size_t ply_type_size(const std::string& t) {
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" || t == "float32") return 4;
  if (t == "double" || t == "float64") return 8;
  return 0;
}

}  // namespace

PointCloud read_ply(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw Error("cannot open " + path);
  std::string line;
  if (!std::getline(f, line) || line != "ply") throw Error(path + ": not a PLY file");
  size_t count = 0;
  bool in_vertex = false, seen_vertex = false, binary_le = false;
  struct Prop { std::string name, type; size_t offset; };
  std::vector<Prop> props;
  size_t stride = 0;
  for (;;) {
    if (!std::getline(f, line)) throw Error(path + ": PLY header has no end_header");
    if (line == "end_header") break;
    std::istringstream ls(line);
    std::string kw;
    ls >> kw;
    if (kw == "format") {
      std::string fmt;
      ls >> fmt;
      binary_le = fmt == "binary_little_endian";
    } else if (kw == "element") {
      std::string name;
      ls >> name;
      if (seen_vertex && !in_vertex) continue;
      if (name == "vertex") {
        if (!(ls >> count)) throw Error(path + ": bad vertex count");
        in_vertex = seen_vertex = true;
      } else {
        if (!seen_vertex) throw Error(path + ": element '" + name + "' before vertex is not supported");
        in_vertex = false;
      }
    } else if (kw == "property" && in_vertex) {
      std::string type, name;
      ls >> type >> name;
      const size_t sz = ply_type_size(type);
      if (sz == 0) throw Error(path + ": unsupported vertex property type '" + type + "'");
      props.push_back({name, type, stride});
      stride += sz;
    }
  }
  if (!binary_le) throw Error(path + ": only binary_little_endian PLY is supported");
  auto find = [&](const std::string& name, const std::string& type) -> const Prop* {
    for (auto& p : props)
      if (p.name == name) {
        if (p.type != type && !(type == "float" && p.type == "float32") && !(type == "uchar" && p.type == "uint8"))
          throw Error(path + ": property " + name + " has type " + p.type + ", expected " + type);
        return &p;
      }
    return nullptr;
  };
  // Coordinates may be float or double (reference scans often are double); read as float.
  auto find_coord = [&](const std::string& name) -> const Prop* {
    for (auto& p : props)
      if (p.name == name) {
        if (p.type == "double" || p.type == "float64") return &p;
        return find(name, "float");
      }
    return nullptr;
  };
  const Prop *px = find_coord("x"), *py = find_coord("y"), *pz = find_coord("z");
  if (!px || !py || !pz) throw Error(path + ": vertex needs float or double x, y, z");
  const Prop *pr = find("red", "uchar"), *pg = find("green", "uchar"), *pb = find("blue", "uchar");
  const Prop* pc = find("confidence", "float");

  // Bound the allocation by the bytes actually present.
  const std::streampos body = f.tellg();
  f.seekg(0, std::ios::end);
  const std::streamoff avail = f.tellg() - body;
  f.seekg(body);
  if (stride == 0 || count > size_t(avail) / stride)
    throw Error(path + ": PLY declares " + std::to_string(count) + " vertices but the file is truncated");

  PointCloud cloud;
  cloud.xyz.resize(count);
  cloud.rgb.resize(count);
  if (pc) cloud.conf.resize(count);
  std::vector<char> rec(stride);
  auto get_f = [&](const Prop* p) {
    if (p->type == "double" || p->type == "float64") {
      double d;
      std::memcpy(&d, rec.data() + p->offset, 8);
      return float(d);
    }
    float v;
    std::memcpy(&v, rec.data() + p->offset, 4);
    return v;
  };
  auto get_u8 = [&](const Prop* p) { return uint8_t(rec[p->offset]); };
  for (size_t i = 0; i < count; ++i) {
    if (!f.read(rec.data(), std::streamsize(stride))) throw Error(path + ": truncated vertex data");
    cloud.xyz[i] = {get_f(px), get_f(py), get_f(pz)};
    cloud.rgb[i] = {pr ? get_u8(pr) : uint8_t(128), pg ? get_u8(pg) : uint8_t(128), pb ? get_u8(pb) : uint8_t(128)};
    if (pc) cloud.conf[i] = get_f(pc);
  }
  return cloud;
}

}  // namespace r3
