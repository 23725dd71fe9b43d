#pragma once
// Pickles of numpy arrays as numpy writes them (protocol 2+ reduce protocol:
// _reconstruct(ndarray, (0,), b'b') then BUILD (1, shape, dtype, fortran,
// bytes)), built opcode by opcode for the numpy-pickle and codebook tests.
#include <cstring>
#include <string>
#include <vector>

#include "model/checkpoint/pth_writer.h"

namespace r3::test {

inline void emit_bytes(PickleEmitter& e, const std::string& data) {
  e.op('B').le(data.size(), 4).raw(data);  // BINBYTES
}

// An ndarray of raw `data` with numpy type string `type` ('f4') and byte order `order` ('<').
inline void emit_ndarray(PickleEmitter& e, const std::vector<int64_t>& shape, const std::string& type,
                         const std::string& data, bool fortran = false, const std::string& order = "<") {
  e.global("numpy.core.multiarray", "_reconstruct").global("numpy", "ndarray").integer(0).tuple1();
  emit_bytes(e, "b");
  e.tuple3().reduce();
  e.mark().integer(1).mark();
  for (int64_t d : shape) e.integer(d);
  e.tuple();
  e.global("numpy", "dtype").str(type).boolean(false).boolean(true).tuple3().reduce();
  e.mark().integer(3).str(order).none().none().none().integer(-1).integer(-1).integer(0).tuple().build();
  e.boolean(fortran);
  emit_bytes(e, data);
  e.tuple().build();
}

inline std::string float_bytes(const std::vector<float>& v) {
  std::string s(v.size() * sizeof(float), '\0');
  std::memcpy(s.data(), v.data(), s.size());
  return s;
}

// asmk's Codebook.state_dict(): {'type': 'Codebook', 'params': {'size': size},
// 'state': {'centroids': float32 [rows, dim]}}.
inline std::vector<std::byte> codebook_pickle(int size, int rows, int dim, const std::vector<float>& centroids) {
  PickleEmitter e;
  e.proto(4).empty_dict().mark();
  e.str("type").str("Codebook");
  e.str("params").empty_dict().str("size").integer(size).setitem();
  e.str("state").empty_dict().str("centroids");
  emit_ndarray(e, {rows, dim}, "f4", float_bytes(centroids));
  e.setitem();
  e.setitems().stop();
  return e.bytes;
}

}  // namespace r3::test
