#include "model/checkpoint/pth_file.h"

#include <cstring>

#include "core/error.h"
#include "model/checkpoint/pickle.h"

namespace r3 {
namespace {

constexpr int64_t kMaxDim = int64_t(1) << 40, kMaxNumel = int64_t(1) << 48;

struct Resolver {
  const ZipArchive& zip;
  const std::string& prefix;  // "archive/"

  HostTensor tensor(const pickle::Unpickled& u, const pickle::Value& t, const std::string& key) const {
    const std::string where = zip.path() + ": tensor '" + key + "'";
    const pickle::Value& s = u.at(t.storage);
    const ZipEntry* e = zip.find(prefix + "data/" + s.text);
    if (!e) throw Error(where + ": its storage '" + s.text + "' has no entry " + prefix + "data/" + s.text);
    const auto bytes = zip.stored_data(*e);
    const int64_t elem = int64_t(dtype_size(t.dtype));
    if (uint64_t(s.numel) > bytes.size() / uint64_t(elem))
      throw Error(where + ": storage '" + s.text + "' declares " + std::to_string(s.numel) + " elements but its entry holds " +
                  std::to_string(bytes.size()) + " bytes");
    HostTensor out;
    out.dtype = t.dtype;
    out.shape = t.shape;
    int64_t numel = 1, last = t.storage_offset;  // index of the last element read
    bool contiguous = true;
    int64_t expect_stride = 1;
    for (size_t k = t.shape.size(); k-- > 0;) {
      const int64_t n = t.shape[k], st = t.stride[k];
      if (n > kMaxDim || (n && numel > kMaxNumel / n)) throw Error(where + ": absurd shape " + out.shape_str());
      numel *= n;
      if (n > 1 && st != expect_stride) contiguous = false;
      expect_stride *= n;
    }
    if (numel == 0) {
      out.owner = zip.owner();
      out.data = bytes.data();
      out.nbytes = 0;
      return out;
    }
    if (numel > s.numel)
      throw Error(where + ": shape " + out.shape_str() + " has " + std::to_string(numel) + " elements but its storage only " +
                  std::to_string(s.numel));
    auto past_end = [&] {
      return Error(where + ": offset " + std::to_string(t.storage_offset) + " with shape " + out.shape_str() +
                   " reads past the end of storage '" + s.text + "' (" + std::to_string(s.numel) + " elements)");
    };
    if (t.storage_offset >= s.numel) throw past_end();
    for (size_t k = 0; k < t.shape.size(); ++k) {
      const int64_t n1 = t.shape[k] - 1, st = t.stride[k];
      if (n1 <= 0 || st == 0) continue;
      if (n1 > (s.numel - 1 - last) / st) throw past_end();  // overflow-free form of last + n1 * st < numel
      last += n1 * st;
    }
    const std::byte* base = bytes.data() + t.storage_offset * elem;
    out.nbytes = size_t(numel * elem);
    if (contiguous && reinterpret_cast<uintptr_t>(base) % uintptr_t(elem) == 0) {
      out.owner = zip.owner();
      out.data = base;
      return out;
    }
    // Strided or misaligned: gather into a contiguous buffer (numel <= storage size, so bounded by the file).
    auto buf = std::make_shared<std::vector<std::byte>>(out.nbytes);
    std::vector<int64_t> idx(t.shape.size(), 0);
    for (int64_t n = 0; n < numel; ++n) {
      int64_t off = t.storage_offset;
      for (size_t k = 0; k < idx.size(); ++k) off += idx[k] * t.stride[k];
      std::memcpy(buf->data() + n * elem, bytes.data() + off * elem, size_t(elem));
      for (size_t k = idx.size(); k-- > 0;) {
        if (++idx[k] < t.shape[k]) break;
        idx[k] = 0;
      }
    }
    out.data = buf->data();
    out.owner = buf;
    return out;
  }
};

// A pickled literal as a ConfigValue; false for anything else (objects, dicts, tensors).
bool literal(const pickle::Unpickled& u, pickle::Ref r, ConfigValue& out, int depth = 0) {
  const pickle::Value& v = u.at(r);
  switch (v.kind) {
    case pickle::Kind::None: out.type = ConfigValue::Type::None; return true;
    case pickle::Kind::Bool: out = config_bool(v.i != 0); return true;
    case pickle::Kind::Int: out = config_int(v.i); return true;
    case pickle::Kind::Float: out = config_float(v.f); return true;
    case pickle::Kind::String: out = config_string(v.text); return true;
    case pickle::Kind::Tuple:
    case pickle::Kind::List: {
      if (depth > 4) return false;
      out.type = v.kind == pickle::Kind::Tuple ? ConfigValue::Type::Tuple : ConfigValue::Type::List;
      out.items.clear();
      for (pickle::Ref item : v.items) {
        ConfigValue c;
        if (!literal(u, item, c, depth + 1)) return false;
        out.items.push_back(std::move(c));
      }
      return true;
    }
    default: return false;
  }
}

}  // namespace

PthContents read_pth(const std::string& path) { return read_pth(ZipArchive::open(path)); }

PthContents read_pth(const ZipArchive& zip) {
  PthContents c;
  std::string pkl;
  for (auto& [name, e] : zip.entries()) {
    auto slash = name.find('/');
    if (slash == std::string::npos || name.substr(slash + 1) != "data.pkl") continue;
    if (!pkl.empty()) throw Error(zip.path() + ": more than one data.pkl in the archive");
    pkl = name;
    c.archive_name = name.substr(0, slash);
  }
  if (pkl.empty())
    throw Error(zip.path() + ": not a torch.save checkpoint (no <archive>/data.pkl entry; legacy pre-1.6 files are "
                "not supported)");
  const std::string prefix = c.archive_name + "/";
  if (const ZipEntry* bo = zip.find(prefix + "byteorder")) {
    auto b = zip.stored_data(*bo, true);
    if (std::string(reinterpret_cast<const char*>(b.data()), b.size()) != "little")
      throw Error(zip.path() + ": big-endian checkpoints are not supported");
  }
  const auto pkl_bytes = zip.stored_data(*zip.find(pkl), true);
  const pickle::Unpickled u = pickle::unpickle(pkl_bytes, zip.path() + ":" + pkl);
  const pickle::Value& root = u.at(u.root);
  if (root.kind != pickle::Kind::Dict) throw Error(zip.path() + ": checkpoint is a " + u.describe(u.root) + ", not a dict");
  for (size_t k = 0; k + 1 < root.items.size(); k += 2)
    if (u.at(root.items[k]).kind == pickle::Kind::String) c.top_level_keys.push_back(u.at(root.items[k]).text);

  pickle::Ref model = u.dict_get(u.root, "model");
  if (model < 0) {
    // A bare state dict (torch.save(model.state_dict())): accept it if its values are tensors.
    bool all_tensors = !root.items.empty();
    for (size_t k = 1; k < root.items.size(); k += 2) all_tensors &= u.at(root.items[k]).kind == pickle::Kind::Tensor;
    if (!all_tensors) throw Error(zip.path() + ": checkpoint has no 'model' entry");
    model = u.root;
  }
  const pickle::Value& sd = u.at(model);
  if (sd.kind != pickle::Kind::Dict) throw Error(zip.path() + ": 'model' is a " + u.describe(model) + ", not a state dict");
  Resolver r{zip, prefix};
  for (size_t k = 0; k + 1 < sd.items.size(); k += 2) {
    const pickle::Value& key = u.at(sd.items[k]);
    const pickle::Value& val = u.at(sd.items[k + 1]);
    if (key.kind != pickle::Kind::String) throw Error(zip.path() + ": state dict key " + u.describe(sd.items[k]) + " is not a string");
    if (val.kind != pickle::Kind::Tensor) continue;  // non-tensor entries (extra state) carry no weights
    c.weights.insert_or_assign(key.text, r.tensor(u, val, key.text));
  }

  pickle::Ref args = u.dict_get(u.root, "args");
  if (args >= 0) {
    pickle::Ref m = u.at(args).kind == pickle::Kind::Dict ? u.dict_get(args, "model") : u.attr_get(args, "model");
    if (m >= 0 && u.at(m).kind == pickle::Kind::String) c.constructor = u.at(m).text;
    const pickle::Value& a = u.at(args);
    const std::vector<pickle::Ref>& fields = a.kind == pickle::Kind::Dict ? a.items : a.attrs;
    for (size_t k = 0; k + 1 < fields.size(); k += 2) {
      ConfigValue v;
      if (u.at(fields[k]).kind == pickle::Kind::String && literal(u, fields[k + 1], v))
        c.args.emplace_back(u.at(fields[k]).text, std::move(v));
    }
  }
  return c;
}

}  // namespace r3
