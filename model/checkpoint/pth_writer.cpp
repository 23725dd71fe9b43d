#include "model/checkpoint/pth_writer.h"

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>

#include "core/error.h"
#include "model/checkpoint/pth_zip.h"

namespace r3 {

PickleEmitter& PickleEmitter::op(uint8_t code) { return u8(code); }
PickleEmitter& PickleEmitter::u8(uint8_t v) {
  bytes.push_back(std::byte(v));
  return *this;
}
PickleEmitter& PickleEmitter::le(uint64_t v, int n) {
  for (int i = 0; i < n; ++i) bytes.push_back(std::byte((v >> (8 * i)) & 0xff));
  return *this;
}
PickleEmitter& PickleEmitter::raw(const std::string& s) {
  for (char c : s) bytes.push_back(std::byte(c));
  return *this;
}
PickleEmitter& PickleEmitter::integer(int64_t v) {
  if (v >= 0 && v < 256) return op('K').u8(uint8_t(v));
  if (v >= 0 && v < 65536) return op('M').le(uint64_t(v), 2);
  if (v >= INT32_MIN && v <= INT32_MAX) return op('J').le(uint64_t(uint32_t(int32_t(v))), 4);
  return op(0x8a).u8(8).le(uint64_t(v), 8);  // LONG1, 8 bytes two's complement
}
PickleEmitter& PickleEmitter::real(double v) {
  uint64_t b;
  std::memcpy(&b, &v, 8);
  op('G');
  for (int i = 7; i >= 0; --i) u8(uint8_t(b >> (8 * i)));
  return *this;
}
PickleEmitter& PickleEmitter::str(const std::string& s) { return op('X').le(s.size(), 4).raw(s); }
PickleEmitter& PickleEmitter::global(const std::string& module, const std::string& name) {
  return op('c').raw(module + "\n" + name + "\n");
}
PickleEmitter& PickleEmitter::put(uint32_t k) { return k < 256 ? op('q').u8(uint8_t(k)) : op('r').le(k, 4); }
PickleEmitter& PickleEmitter::get(uint32_t k) { return k < 256 ? op('h').u8(uint8_t(k)) : op('j').le(k, 4); }

ZipWriter::ZipWriter(const std::string& path) : path_(path), tmp_(path + ".partial") {
  out_.open(tmp_, std::ios::binary | std::ios::trunc);
  if (!out_) throw Error(path + ": cannot write");
}

ZipWriter::~ZipWriter() {
  if (!finished_) {
    out_.close();
    std::remove(tmp_.c_str());
  }
}

void ZipWriter::put(const void* p, size_t n) {
  out_.write(static_cast<const char*>(p), std::streamsize(n));
  pos_ += n;
}

namespace {
void le_into(std::vector<uint8_t>& b, uint64_t v, int n) {
  for (int i = 0; i < n; ++i) b.push_back(uint8_t(v >> (8 * i)));
}
}  // namespace

void ZipWriter::add(const std::string& name, std::span<const std::byte> data) {
  const uint32_t crc = crc32(data);
  if (pos_ > 0xffffffffu || data.size() > 0xffffffffu) throw Error(path_ + ": zip64 output is not supported");
  // Pad the extra field so the data starts at a multiple of 64.
  size_t header = 30 + name.size();
  size_t pad = (64 - (pos_ + header + 4) % 64) % 64;
  std::vector<uint8_t> h;
  le_into(h, 0x04034b50, 4);
  le_into(h, 20, 2);  // version needed
  le_into(h, 0, 2);   // flags
  le_into(h, 0, 2);   // stored
  le_into(h, 0, 4);   // time, date
  le_into(h, crc, 4);
  le_into(h, data.size(), 4);
  le_into(h, data.size(), 4);
  le_into(h, name.size(), 2);
  le_into(h, 4 + pad, 2);
  h.insert(h.end(), name.begin(), name.end());
  le_into(h, 0x4246, 2);  // "FB", the id torch uses for its padding
  le_into(h, pad, 2);
  h.resize(h.size() + pad, 'Z');
  entries_.push_back({name, crc, data.size(), pos_});
  put(h.data(), h.size());
  put(data.data(), data.size());
}

void ZipWriter::finish() {
  const uint64_t dir = pos_;
  for (auto& e : entries_) {
    std::vector<uint8_t> h;
    le_into(h, 0x02014b50, 4);
    le_into(h, 20, 2);
    le_into(h, 20, 2);
    le_into(h, 0, 2);
    le_into(h, 0, 2);
    le_into(h, 0, 4);
    le_into(h, e.crc, 4);
    le_into(h, e.size, 4);
    le_into(h, e.size, 4);
    le_into(h, e.name.size(), 2);
    le_into(h, 0, 2);  // extra
    le_into(h, 0, 2);  // comment
    le_into(h, 0, 2);  // disk
    le_into(h, 0, 2);  // internal attributes
    le_into(h, 0, 4);  // external attributes
    le_into(h, e.offset, 4);
    h.insert(h.end(), e.name.begin(), e.name.end());
    put(h.data(), h.size());
  }
  const uint64_t dir_size = pos_ - dir;
  if (pos_ > 0xffffffffu || entries_.size() > 0xffff) throw Error(path_ + ": zip64 output is not supported");
  std::vector<uint8_t> h;
  le_into(h, 0x06054b50, 4);
  le_into(h, 0, 4);
  le_into(h, entries_.size(), 2);
  le_into(h, entries_.size(), 2);
  le_into(h, dir_size, 4);
  le_into(h, dir, 4);
  le_into(h, 0, 2);
  put(h.data(), h.size());
  out_.flush();
  if (!out_) throw Error(path_ + ": write failed (disk full?)");
  out_.close();
  std::error_code ec;
  std::filesystem::rename(tmp_, path_, ec);
  if (ec) throw Error(path_ + ": cannot rename the finished file into place: " + ec.message());
  finished_ = true;
}

const char* torch_storage_class(DType t) {
  switch (t) {
    case DType::F32: return "FloatStorage";
    case DType::F16: return "HalfStorage";
    case DType::BF16: return "BFloat16Storage";
    case DType::F64: return "DoubleStorage";
    case DType::I64: return "LongStorage";
    case DType::I32: return "IntStorage";
    case DType::I16: return "ShortStorage";
    case DType::I8: return "CharStorage";
    case DType::U8: return "ByteStorage";
    case DType::Bool: return "BoolStorage";
  }
  return "?";
}

void write_pth(const std::string& path, const std::string& constructor,
               const std::vector<std::pair<std::string, HostTensor>>& weights, int64_t epoch,
               const std::string& archive_name) {
  PickleEmitter p;
  uint32_t memo = 0;
  p.proto(2).empty_dict().put(memo++).mark();
  p.str("model").global("collections", "OrderedDict").empty_tuple().reduce().put(memo++).mark();
  std::map<const std::byte*, std::pair<std::string, size_t>> storages;  // data -> key, bytes
  std::vector<std::pair<std::string, const HostTensor*>> order;
  for (auto& [name, t] : weights) {
    auto [it, fresh] = storages.try_emplace(t.data, std::to_string(storages.size()), t.nbytes);
    if (!fresh && it->second.second != t.nbytes)
      throw Error(path + ": tensors sharing bytes must have the same size ('" + name + "')");
    if (fresh) order.emplace_back(it->second.first, &t);
    const int64_t elem = int64_t(dtype_size(t.dtype));
    p.str(name).global("torch._utils", "_rebuild_tensor_v2").mark();
    p.mark().str("storage").global("torch", torch_storage_class(t.dtype)).str(it->second.first).str("cpu")
        .integer(int64_t(t.nbytes) / elem).tuple().binpersid();
    p.integer(0).mark();
    for (int64_t d : t.shape) p.integer(d);
    p.tuple().mark();
    int64_t stride = 1;
    std::vector<int64_t> strides(t.shape.size());
    for (size_t k = t.shape.size(); k-- > 0;) {
      strides[k] = stride;
      stride *= t.shape[k];
    }
    for (int64_t s : strides) p.integer(s);
    p.tuple().boolean(false).global("collections", "OrderedDict").empty_tuple().reduce().tuple().reduce();
  }
  p.setitems();
  p.str("args").global("argparse", "Namespace").empty_tuple().newobj().empty_dict().str("model").str(constructor)
      .setitem().build();
  p.str("epoch").integer(epoch).setitems().stop();

  ZipWriter z(path);
  const std::string pre = archive_name + "/";
  z.add(pre + "data.pkl", std::span<const std::byte>(p.bytes));
  z.add(pre + "byteorder", std::string("little"));
  for (auto& [key, t] : order) z.add(pre + "data/" + key, std::span(t->data, t->nbytes));
  z.add(pre + "version", std::string("3\n"));
  z.finish();
}

}  // namespace r3
