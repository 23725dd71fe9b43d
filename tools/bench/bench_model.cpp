#include "tools/bench/bench_model.h"

#include <random>

namespace r3::bench {
namespace {

HostTensor random_tensor(std::vector<int64_t> shape, uint32_t seed, float lo, float hi) {
  int64_t n = 1;
  for (auto d : shape) n *= d;
  std::vector<float> v(static_cast<size_t>(n));
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> d(lo, hi);
  for (auto& x : v) x = d(rng);
  return HostTensor::from_floats(std::move(shape), std::move(v));
}

}  // namespace

BenchModel::BenchModel(Context& ctx, const ModelDescription& cfg, WeightLookup lookup, WeightStorage storage, int B,
                       int H, int W)
    : kind(cfg.kind),
      img1(random_tensor({B, 3, H, W}, 1, -1, 1)),
      img2(random_tensor({B, 3, H, W}, 2, -1, 1)),
      pts(random_tensor({B, H, W, 3}, 3, -2, 2)),
      conf(random_tensor({B, H, W}, 4, 0.5f, 1)) {
  if (kind == ModelDescription::Kind::Regist3R)
    net = std::make_unique<Regist3RNetwork>(ctx, cfg, std::move(lookup), storage);
  else
    net = std::make_unique<Dust3rNetwork>(ctx, cfg, std::move(lookup), storage);
}

void BenchModel::forward() {
  if (kind == ModelDescription::Kind::Regist3R)
    static_cast<Regist3RNetwork&>(*net).forward(img1, pts, conf, img2);
  else
    static_cast<Dust3rNetwork&>(*net).forward(img1, img2);
}

}  // namespace r3::bench
