#include "model/checkpoint/numpy_pickle.h"

#include <cstring>
#include <memory>

#include "core/error.h"
#include "model/checkpoint/file_map.h"

namespace r3 {
namespace {

using pickle::Kind;
using pickle::Ref;
using pickle::Unpickled;

constexpr int kMaxDims = 16;
constexpr int64_t kMaxNumel = int64_t(1) << 40;

// numpy's type string ('f4', '<f4', '|b1') -> our dtype; the byte order comes
// from the dtype's BUILD state, a prefix in the string is also accepted.
DType dtype_of(const Unpickled& u, Ref r, const std::string& where) {
  const pickle::Value& d = u.at(r);
  if (d.kind != Kind::Object || d.text != "numpy.dtype")
    throw Error(where + ": array dtype is a " + u.describe(r) + ", not a numpy.dtype");
  std::string spec = d.text2;
  char order = '=';
  if (!spec.empty() && (spec[0] == '<' || spec[0] == '>' || spec[0] == '|' || spec[0] == '=')) {
    order = spec[0];
    spec = spec.substr(1);
  }
  if (d.state >= 0) {
    // (version, byteorder, subarray, names, fields, elsize, alignment, flags)
    const pickle::Value& st = u.at(d.state);
    if (st.items.size() < 2 || u.at(st.items[1]).kind != Kind::String)
      throw Error(where + ": numpy.dtype state has no byte order");
    order = u.at(st.items[1]).text.empty() ? '=' : u.at(st.items[1]).text[0];
    for (size_t k = 2; k < std::min<size_t>(st.items.size(), 5); ++k)
      if (u.at(st.items[k]).kind != Kind::None)
        throw Error(where + ": structured or sub-array numpy dtypes are not supported");
  }
  if (order == '>') throw Error(where + ": big-endian numpy arrays are not supported");
  static const struct { const char* spec; DType dtype; } kTypes[] = {
      {"f4", DType::F32}, {"f8", DType::F64}, {"f2", DType::F16}, {"i8", DType::I64}, {"i4", DType::I32},
      {"i2", DType::I16}, {"i1", DType::I8},  {"u1", DType::U8},  {"b1", DType::Bool}};
  for (auto& t : kTypes)
    if (spec == t.spec) return t.dtype;
  throw Error(where + ": numpy dtype '" + d.text2 + "' is not supported (floats, signed integers, uint8, bool)");
}

}  // namespace

pickle::Unpickled read_numpy_pickle(const std::string& path) {
  auto map = map_file(path);
  return pickle::unpickle(std::span<const std::byte>(map->data, map->size), path, pickle::Vocabulary::NumpyArrays);
}

HostTensor ndarray_tensor(const Unpickled& u, Ref r, const std::string& where) {
  if (r < 0) throw Error(where + ": missing");
  const pickle::Value& a = u.at(r);
  if (a.kind != Kind::Object || a.text != "numpy.ndarray")
    throw Error(where + ": is a " + u.describe(r) + ", not a numpy array");
  if (a.state < 0) throw Error(where + ": numpy array without state (BUILD missing)");
  // (version, shape, dtype, is_fortran, data)
  const pickle::Value& st = u.at(a.state);
  if (st.items.size() != 5 || u.at(st.items[0]).kind != Kind::Int)
    throw Error(where + ": numpy array state is not (version, shape, dtype, is_fortran, data)");
  const pickle::Value& shape_v = u.at(st.items[1]);
  if (shape_v.kind != Kind::Tuple) throw Error(where + ": numpy array shape is a " + u.describe(st.items[1]));
  if (shape_v.items.size() > size_t(kMaxDims)) throw Error(where + ": numpy array has more than 16 dimensions");
  HostTensor out;
  out.dtype = dtype_of(u, st.items[2], where);
  int64_t numel = 1;
  for (Ref d : shape_v.items) {
    const pickle::Value& n = u.at(d);
    if (n.kind != Kind::Int || n.i < 0) throw Error(where + ": numpy array shape holds " + u.describe(d));
    if (n.i && numel > kMaxNumel / n.i) throw Error(where + ": absurd numpy array shape");
    numel *= n.i;
    out.shape.push_back(n.i);
  }
  const pickle::Value& fortran = u.at(st.items[3]);
  if (fortran.kind != Kind::Bool && fortran.kind != Kind::Int)
    throw Error(where + ": numpy array is_fortran flag is a " + u.describe(st.items[3]));
  const pickle::Value& data = u.at(st.items[4]);
  if (data.kind != Kind::Bytes && data.kind != Kind::String)
    throw Error(where + ": numpy array data is a " + u.describe(st.items[4]) +
                " (object arrays and protocol-2 byte encodings are not supported)");
  const size_t elem = dtype_size(out.dtype);
  if (data.text.size() != size_t(numel) * elem)
    throw Error(where + ": numpy array data holds " + std::to_string(data.text.size()) + " bytes but shape " +
                out.shape_str() + " of " + dtype_name(out.dtype) + " needs " + std::to_string(size_t(numel) * elem));
  auto buf = std::make_shared<std::vector<std::byte>>(data.text.size());
  const std::byte* src = reinterpret_cast<const std::byte*>(data.text.data());
  if (fortran.i && out.shape.size() > 1) {
    // Fortran order: the first index is fastest; gather into C order.
    std::vector<int64_t> idx(out.shape.size(), 0);
    for (int64_t n = 0; n < numel; ++n) {
      int64_t off = 0, stride = 1;
      for (size_t k = 0; k < idx.size(); ++k) {
        off += idx[k] * stride;
        stride *= out.shape[k];
      }
      std::memcpy(buf->data() + size_t(n) * elem, src + size_t(off) * elem, elem);
      for (size_t k = idx.size(); k-- > 0;) {
        if (++idx[k] < out.shape[k]) break;
        idx[k] = 0;
      }
    }
  } else if (!buf->empty()) {
    std::memcpy(buf->data(), src, buf->size());
  }
  out.nbytes = buf->size();
  out.data = buf->data();
  out.owner = buf;
  return out;
}

}  // namespace r3
