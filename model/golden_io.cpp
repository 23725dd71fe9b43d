#include "model/golden_io.h"

namespace r3 {

std::vector<std::string> forward_tensor_order(const ModelDescription& cfg) {
  std::vector<std::string> order;
  const int D = cfg.dec_depth;
  if (cfg.kind == ModelDescription::Kind::Regist3R) {
    order = {"ref_input_normalized", "enc_ref", "enc"};
    for (int i = 0; i <= D; ++i) order.push_back("dec_" + std::to_string(i));
    order.insert(order.end(), {"head_raw", "pts3d", "conf"});
  } else {
    order = {"enc_1", "enc_2"};
    for (int i = 0; i <= D; ++i) {
      order.push_back("dec1_" + std::to_string(i));
      order.push_back("dec2_" + std::to_string(i));
    }
    order.insert(order.end(), {"head_raw_1", "head_raw_2", "pts3d_1", "conf_1", "pts3d_2", "conf_2"});
  }
  return order;
}

std::unique_ptr<NetworkBase> make_network(Context& ctx, const ModelDescription& cfg, WeightLookup lookup,
                                          WeightStorage storage) {
  if (cfg.kind == ModelDescription::Kind::Regist3R) return std::make_unique<Regist3RNetwork>(ctx, cfg, std::move(lookup), storage);
  return std::make_unique<Dust3rNetwork>(ctx, cfg, std::move(lookup), storage);
}

TensorMap run_forward(NetworkBase& net, const SafetensorsFile& in, bool intermediates) {
  if (net.config().kind == ModelDescription::Kind::Regist3R) {
    auto& r = static_cast<Regist3RNetwork&>(net);
    return r.forward(in.at("img_ref"), in.at("pts_ref"), in.at("conf_ref"), in.at("img"), intermediates);
  }
  auto& d = static_cast<Dust3rNetwork&>(net);
  return d.forward(in.at("img1"), in.at("img2"), intermediates);
}

}  // namespace r3
