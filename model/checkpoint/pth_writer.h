#pragma once
// Writers for the torch.save format, for generated test and benchmark
// checkpoints: a pickle byte emitter, a stored-entry zip writer (data aligned
// at 64 bytes like torch's), and write_pth on top of both.
#include <cstdint>
#include <fstream>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "core/host_tensor.h"

namespace r3 {

// Emits pickle opcodes (protocol 2 framing). Low level on purpose: tests use it
// to build hostile pickles too.
class PickleEmitter {
 public:
  std::vector<std::byte> bytes;

  PickleEmitter& op(uint8_t code);
  PickleEmitter& proto(int v = 2) { return op(0x80).u8(uint8_t(v)); }
  PickleEmitter& mark() { return op('('); }
  PickleEmitter& stop() { return op('.'); }
  PickleEmitter& none() { return op('N'); }
  PickleEmitter& boolean(bool b) { return op(b ? 0x88 : 0x89); }
  PickleEmitter& integer(int64_t v);
  PickleEmitter& real(double v);                // BINFLOAT
  PickleEmitter& str(const std::string& s);     // BINUNICODE
  PickleEmitter& global(const std::string& module, const std::string& name);  // GLOBAL
  PickleEmitter& empty_dict() { return op('}'); }
  PickleEmitter& empty_tuple() { return op(')'); }
  PickleEmitter& empty_list() { return op(']'); }
  PickleEmitter& tuple() { return op('t'); }    // since MARK
  PickleEmitter& tuple1() { return op(0x85); }
  PickleEmitter& tuple2() { return op(0x86); }
  PickleEmitter& tuple3() { return op(0x87); }
  PickleEmitter& reduce() { return op('R'); }
  PickleEmitter& newobj() { return op(0x81); }
  PickleEmitter& build() { return op('b'); }
  PickleEmitter& setitem() { return op('s'); }
  PickleEmitter& setitems() { return op('u'); }  // since MARK
  PickleEmitter& binpersid() { return op('Q'); }
  PickleEmitter& put(uint32_t k);                // BINPUT / LONG_BINPUT
  PickleEmitter& get(uint32_t k);                // BINGET / LONG_BINGET
  PickleEmitter& u8(uint8_t v);
  PickleEmitter& le(uint64_t v, int n);
  PickleEmitter& raw(const std::string& s);
};

// Writes a zip archive of stored entries; each entry's data starts at a
// multiple of 64 bytes (padding in the local header's extra field).
class ZipWriter {
 public:
  explicit ZipWriter(const std::string& path);
  ~ZipWriter();
  void add(const std::string& name, std::span<const std::byte> data);
  void add(const std::string& name, const std::string& data) {
    add(name, std::span(reinterpret_cast<const std::byte*>(data.data()), data.size()));
  }
  void finish();  // writes the central directory; renames the file into place

 private:
  struct Entry { std::string name; uint32_t crc; uint64_t size, offset; };
  std::string path_, tmp_;
  std::ofstream out_;
  uint64_t pos_ = 0;
  std::vector<Entry> entries_;
  bool finished_ = false;
  void put(const void* p, size_t n);
};

// A checkpoint in the official layout: {'model': OrderedDict(name -> tensor),
// 'args': argparse.Namespace(model=constructor), 'epoch': epoch}. Tensors that
// share their bytes (same data pointer and size) share one storage, as torch does.
void write_pth(const std::string& path, const std::string& constructor,
               const std::vector<std::pair<std::string, HostTensor>>& weights, int64_t epoch = 0,
               const std::string& archive_name = "archive");

// The torch storage class for a dtype ("FloatStorage", ...).
const char* torch_storage_class(DType t);

}  // namespace r3
