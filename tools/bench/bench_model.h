#pragma once
// A network with fixed random inputs of one size, for `bench model` and `tune`.
#include <memory>

#include "model/networks.h"

namespace r3::bench {

// The weights' values do not matter for timing: `lookup` may be random weights.
struct BenchModel {
  BenchModel(Context& ctx, const ModelDescription& cfg, WeightLookup lookup, WeightStorage storage, int batch, int H,
             int W);
  void forward();  // one pair: Regist3R reference side + target, or DUSt3R on two views
  std::unique_ptr<NetworkBase> net;
  ModelDescription::Kind kind;
  HostTensor img1, img2, pts, conf;
};

}  // namespace r3::bench
