#include "pipeline/retrieval/asmk_codebook.h"

#include <cmath>
#include <filesystem>

#include "core/error.h"
#include "model/checkpoint/numpy_pickle.h"

namespace r3 {
namespace {

// asmk's SIZE_SHORTCUTS: '64k' -> 65536.
int parse_size(const std::string& path, const pickle::Unpickled& u, pickle::Ref r) {
  const pickle::Value& v = u.at(r);
  if (v.kind == pickle::Kind::Int) return v.i > 0 && v.i <= (1 << 24) ? int(v.i) : -1;
  if (v.kind == pickle::Kind::String) {
    static const char* kShort[] = {"1k", "2k", "4k", "8k", "16k", "32k", "64k", "128k", "256k", "512k"};
    for (int k = 0; k < 10; ++k)
      if (v.text == kShort[k]) return 1024 << k;
  }
  throw Error(path + ": codebook params.size is " + u.describe(r) + ", not a size");
}

}  // namespace

std::string codebook_path_for(const std::string& retrieval_checkpoint) {
  const std::filesystem::path p(retrieval_checkpoint);
  const std::string name = p.filename().string();
  const auto cut = name.rfind('_');
  // Python's '_'.join(name.split('_')[:-1]): no '_' gives the empty prefix.
  const std::string stem = cut == std::string::npos ? std::string() : name.substr(0, cut);
  return (p.parent_path() / (stem + "_codebook.pkl")).string();
}

AsmkCodebook make_asmk_codebook(std::vector<float> centroids, int size, int dim) {
  if (size <= 0 || dim <= 0 || centroids.size() != size_t(size) * size_t(dim))
    throw Error("codebook: " + std::to_string(centroids.size()) + " values for " + std::to_string(size) + " x " +
                std::to_string(dim) + " centroids");
  AsmkCodebook c;
  c.size = size;
  c.dim = dim;
  c.centroids = std::move(centroids);
  c.sq_norms.resize(static_cast<size_t>(size));
  for (int k = 0; k < size; ++k) {
    float s = 0;
    const float* x = c.centroid(k);
    for (int d = 0; d < dim; ++d) s += x[d] * x[d];
    if (!std::isfinite(s)) throw Error("codebook: centroid " + std::to_string(k) + " is not finite");
    c.sq_norms[size_t(k)] = s;
  }
  return c;
}

AsmkCodebook load_asmk_codebook(const std::string& path, int expected_size, int expected_dim) {
  if (!std::filesystem::is_regular_file(path))
    throw Error(path + ": codebook file not found (the official layout puts <name>_codebook.pkl beside the retrieval "
                "checkpoint; --codebook names another)");
  pickle::Unpickled u;
  try {
    u = read_numpy_pickle(path);
  } catch (const Error& e) {
    throw Error(std::string(e.what()) + " (reading it as the ASMK codebook pickle)");
  }
  const pickle::Value& root = u.at(u.root);
  if (root.kind != pickle::Kind::Dict) throw Error(path + ": codebook pickle is a " + u.describe(u.root) + ", not a dict");
  const pickle::Ref type = u.dict_get(u.root, "type");
  if (type < 0 || u.at(type).kind != pickle::Kind::String || u.at(type).text != "Codebook")
    throw Error(path + ": not an asmk codebook state (its 'type' is not 'Codebook')");
  const pickle::Ref params = u.dict_get(u.root, "params");
  const pickle::Ref size_ref = params < 0 ? -1 : u.dict_get(params, "size");
  if (size_ref < 0) throw Error(path + ": codebook has no params.size");
  const int size = parse_size(path, u, size_ref);
  if (size <= 0) throw Error(path + ": codebook params.size is out of range");
  const pickle::Ref state = u.dict_get(u.root, "state");
  const pickle::Ref cref = state < 0 ? -1 : u.dict_get(state, "centroids");
  if (cref < 0) throw Error(path + ": codebook has no state.centroids");
  const HostTensor t = ndarray_tensor(u, cref, path + ": state.centroids");
  if (t.shape.size() != 2) throw Error(path + ": state.centroids has shape " + t.shape_str() + ", expected [K, D]");
  if (t.dtype != DType::F32 && t.dtype != DType::F64)
    throw Error(path + ": state.centroids has dtype " + dtype_name(t.dtype) + ", expected float32");
  if (t.shape[0] != size)
    throw Error(path + ": state.centroids has " + std::to_string(t.shape[0]) + " rows but params.size is " +
                std::to_string(size));
  if (expected_size > 0 && size != expected_size)
    throw Error(path + ": the codebook has " + std::to_string(size) + " centroids but the retrieval checkpoint was "
                "trained with args.nclusters=" + std::to_string(expected_size));
  if (expected_dim > 0 && t.shape[1] != expected_dim)
    throw Error(path + ": the codebook's centroids have dimension " + std::to_string(t.shape[1]) +
                " but the retrieval head's features have " + std::to_string(expected_dim));
  if (t.shape[1] <= 0) throw Error(path + ": state.centroids has no columns");
  AsmkCodebook c = make_asmk_codebook(t.to_float(), size, int(t.shape[1]));
  c.source_path = path;
  return c;
}

}  // namespace r3
