#include "model/retrieval/retrieval_head.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <numeric>
#include <set>

#include "core/error.h"
#include "model/checkpoint/pth_file.h"

namespace r3 {
namespace {

const ConfigValue* arg(const PthContents& c, const std::string& name) {
  const ConfigValue* found = nullptr;
  for (auto& [k, v] : c.args)
    if (k == name) found = &v;
  return found;
}

std::vector<int> parse_hdims(const std::string& path, const ConfigValue* v) {
  if (!v) throw Error(path + ": args.hdims is missing");
  std::vector<int> dims;
  if (v->type == ConfigValue::Type::Int) return {int(v->i)};
  if (v->is_sequence()) {
    for (auto& d : v->items) {
      if (d.type != ConfigValue::Type::Int) throw Error(path + ": args.hdims=" + v->repr() + " is not a list of ints");
      dims.push_back(int(d.i));
    }
  } else if (v->type == ConfigValue::Type::String) {
    // '1024' or '512_1024'; '' for no projector (the official split on '_').
    if (v->s.empty()) return dims;
    size_t b = 0;
    while (b <= v->s.size()) {
      size_t e = v->s.find('_', b);
      if (e == std::string::npos) e = v->s.size();
      const std::string t = v->s.substr(b, e - b);
      char* end = nullptr;
      long d = t.empty() ? 0 : std::strtol(t.c_str(), &end, 10);
      if (t.empty() || *end) throw Error(path + ": args.hdims='" + v->s + "' is not ints joined by '_'");
      dims.push_back(int(d));
      b = e + 1;
    }
  } else {
    throw Error(path + ": args.hdims=" + v->repr() + " is not a string of ints joined by '_'");
  }
  for (int d : dims)
    if (d <= 0 || d > (1 << 16)) throw Error(path + ": args.hdims has the width " + std::to_string(d));
  return dims;
}

class TensorReader {
 public:
  TensorReader(const PthContents& c, std::string path) : c_(c), path_(std::move(path)) {}
  Eigen::MatrixXd matrix(const std::string& key, int64_t rows, int64_t cols) {
    const HostTensor& t = get(key, {rows, cols});
    auto v = to_double(t);
    Eigen::MatrixXd m(rows, cols);
    for (int64_t r = 0; r < rows; ++r)
      for (int64_t k = 0; k < cols; ++k) m(r, k) = v[size_t(r * cols + k)];
    return m;
  }
  Eigen::VectorXd vector(const std::string& key, int64_t n, std::vector<int64_t> shape = {}) {
    if (shape.empty()) shape = {n};
    auto v = to_double(get(key, shape));
    return Eigen::Map<Eigen::VectorXd>(v.data(), n);
  }
  bool has(const std::string& key) const { return c_.weights.count(key) != 0; }
  void check_no_extras() const {
    for (auto& [k, t] : c_.weights)
      if (!used_.count(k))
        throw Error(path_ + ": unexpected tensor '" + k + "' " + t.shape_str() +
                    " (not part of the RetrievalModel its args describe)");
  }

 private:
  const HostTensor& get(const std::string& key, const std::vector<int64_t>& shape) {
    auto it = c_.weights.find(key);
    if (it == c_.weights.end())
      throw Error(path_ + ": missing tensor '" + key + "' (the retrieval head needs shape " + shape_string(shape) + ")");
    if (it->second.shape != shape)
      throw Error(path_ + ": tensor '" + key + "' has shape " + it->second.shape_str() + " but the retrieval head needs " +
                  shape_string(shape) + " (dimension mismatch with the backbone or args.hdims)");
    used_.insert(key);
    return it->second;
  }
  static std::vector<double> to_double(const HostTensor& t) {
    std::vector<double> out(size_t(t.numel()));
    if (t.dtype == DType::F64) {
      std::memcpy(out.data(), t.data, out.size() * sizeof(double));
    } else {
      auto f = t.to_float();
      std::copy(f.begin(), f.end(), out.begin());
    }
    return out;
  }
  const PthContents& c_;
  std::string path_;
  std::set<std::string> used_;
};

// x [n, d] floats -> (x - m) P in float64 -> float32, as Whitener.forward.
Eigen::MatrixXf whiten(const Whitener& w, const Eigen::MatrixXf& x) {
  Eigen::MatrixXd xd = x.cast<double>();
  xd.rowwise() -= w.m;
  return (xd * w.p).cast<float>();
}

}  // namespace

int RetrievalHead::features_for(int tokens) const {
  const int n = nfeat < 0 ? int(-nfeat * tokens) : int(nfeat);
  return std::min(n, tokens);
}

std::string retrieval_pretrained(const std::string& path) {
  const PthContents c = read_pth(path);
  const ConfigValue* v = arg(c, "pretrained");
  return v && v->type == ConfigValue::Type::String ? v->s : std::string();
}

RetrievalHead load_retrieval_head(const std::string& path, int backbone_dim) {
  const PthContents c = read_pth(path);
  RetrievalHead h;
  h.source_path = path;
  h.backbone_dim = backbone_dim;
  if (c.args.empty()) throw Error(path + ": no 'args' Namespace (not a RetrievalModel checkpoint)");
  if (const ConfigValue* v = arg(c, "pretrained"); v && v->type == ConfigValue::Type::String) h.pretrained = v->s;
  h.hdims = parse_hdims(path, arg(c, "hdims"));
  if (const ConfigValue* v = arg(c, "residual"); v && v->type != ConfigValue::Type::None) {
    if (!v->is_number()) throw Error(path + ": args.residual=" + v->repr() + " is not a bool");
    h.residual = v->number() != 0;
  }
  if (const ConfigValue* v = arg(c, "featweights"); v && !(v->type == ConfigValue::Type::String && v->s == "l2norm"))
    throw Error(path + ": args.featweights=" + v->repr() + " is not supported (only 'l2norm')");
  const ConfigValue* nfeat = arg(c, "nfeat");
  if (!nfeat || !nfeat->is_number()) throw Error(path + ": args.nfeat is missing or not a number");
  h.nfeat = nfeat->number();
  if (!(h.nfeat >= 1 || (h.nfeat < 0 && h.nfeat >= -1)))
    throw Error(path + ": args.nfeat=" + nfeat->repr() + " is neither a count >= 1 nor a fraction in [-1, 0)");
  const ConfigValue* ncl = arg(c, "nclusters");
  if (!ncl || ncl->type != ConfigValue::Type::Int || ncl->i <= 0)
    throw Error(path + ": args.nclusters is missing or not a positive int");
  h.nclusters = int(ncl->i);
  if (const ConfigValue* v = arg(c, "imsize")) {
    if (v->type != ConfigValue::Type::Int || v->i < 16) throw Error(path + ": args.imsize=" + v->repr() + " is not a size");
    h.imsize = int(v->i);
  }
  auto whitened = [&](const char* name) {
    const ConfigValue* v = arg(c, name);
    return v && v->type != ConfigValue::Type::None;
  };
  const int E = backbone_dim;
  h.dim = h.hdims.empty() ? E : h.hdims.back();
  if (h.residual && h.dim != E)
    throw Error(path + ": args.residual needs hdims[-1] (" + std::to_string(h.dim) + ") = the backbone width " +
                std::to_string(E));
  TensorReader r(c, path);
  if (whitened("prewhiten")) h.prewhiten = Whitener{r.vector("prewhiten.m", E, {1, E}).transpose(), r.matrix("prewhiten.p", E, E)};
  int in = E;
  for (size_t i = 0; i < h.hdims.size(); ++i) {
    const bool last = i + 1 == h.hdims.size();
    const std::string p = "projector." + std::to_string(3 * i) + ".";
    ProjectorLayer l;
    l.weight = r.matrix(p + "weight", h.hdims[i], in);
    l.bias = r.vector(p + "bias", h.hdims[i]);
    if (!last) {
      const std::string n = "projector." + std::to_string(3 * i + 1) + ".";
      l.norm_gelu = true;
      l.ln_weight = r.vector(n + "weight", h.hdims[i]);
      l.ln_bias = r.vector(n + "bias", h.hdims[i]);
    }
    in = h.hdims[i];
    h.projector.push_back(std::move(l));
  }
  if (whitened("postwhiten")) {
    if (h.hdims.empty()) throw Error(path + ": args.postwhiten needs a projector (args.hdims is empty)");
    h.postwhiten = Whitener{r.vector("postwhiten.m", h.dim, {1, h.dim}).transpose(), r.matrix("postwhiten.p", h.dim, h.dim)};
  }
  r.check_no_extras();
  return h;
}

LocalFeatures select_local_features(const RetrievalHead& h, const float* tokens, int n_tokens) {
  if (n_tokens <= 0) throw Error("retrieval head: an image without tokens");
  Eigen::MatrixXf x = Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      tokens, n_tokens, h.backbone_dim);
  if (h.prewhiten) x = whiten(*h.prewhiten, x);
  Eigen::MatrixXf y = x;
  if (!h.projector.empty()) {
    // In float64 (the official float32 differs by rounding only).
    Eigen::MatrixXd a = x.cast<double>();
    for (const ProjectorLayer& l : h.projector) {
      Eigen::MatrixXd z = a * l.weight.transpose();
      z.rowwise() += l.bias.transpose();
      if (l.norm_gelu) {
        for (Eigen::Index r = 0; r < z.rows(); ++r) {
          auto row = z.row(r);
          const double mean = row.mean();
          const double var = (row.array() - mean).square().mean();  // biased, as LayerNorm
          row = ((row.array() - mean) / std::sqrt(var + 1e-5)).matrix();
          row = row.cwiseProduct(l.ln_weight.transpose()) + l.ln_bias.transpose();
          for (Eigen::Index k = 0; k < row.size(); ++k) row[k] = 0.5 * row[k] * (1 + std::erf(row[k] / std::sqrt(2.0)));
        }
      }
      a = std::move(z);
    }
    y = a.cast<float>();
    if (h.residual) y += x;
  }
  std::vector<float> attention(static_cast<size_t>(n_tokens));
  for (int t = 0; t < n_tokens; ++t) attention[size_t(t)] = float(y.row(t).cast<double>().norm());
  Eigen::MatrixXf z = h.postwhiten ? whiten(*h.postwhiten, y) : y;

  const int k = h.features_for(n_tokens);
  std::vector<int32_t> order(static_cast<size_t>(n_tokens));
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int32_t a, int32_t b) { return attention[size_t(a)] > attention[size_t(b)]; });
  LocalFeatures out;
  out.features.resize(k, z.cols());
  for (int i = 0; i < k; ++i) {
    const int32_t t = order[size_t(i)];
    out.features.row(i) = z.row(t);
    out.attention.push_back(attention[size_t(t)]);
    out.token_index.push_back(t);
  }
  return out;
}

}  // namespace r3
