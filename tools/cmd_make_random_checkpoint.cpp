// regist3r make-random-checkpoint: full-size official-architecture checkpoints
// with random weights, for load measurements and benchmarks.
#include <chrono>
#include <cmath>
#include <cstdio>

#include "model/checkpoint.h"
#include "model/model_config.h"
#include "model/model_description.h"
#include "model/pth_writer.h"
#include "model/safetensors.h"
#include "model/weight_schema.h"
#include "tools/args.h"
#include "tools/command.h"

namespace r3::tools {
namespace {

// xorshift64*: fast and reproducible from the seed.
struct Rng {
  uint64_t s;
  float uniform() {  // [-1, 1)
    s ^= s >> 12;
    s ^= s << 25;
    s ^= s >> 27;
    return float(int32_t(uint32_t((s * 2685821657736338717ull) >> 32))) * (1.0f / 2147483648.0f);
  }
};

bool ends_with(const std::string& s, const std::string& t) {
  return s.size() >= t.size() && s.compare(s.size() - t.size(), t.size(), t) == 0;
}

int make_random(const std::vector<std::string>& argv) {
  Args a(argv, {"help", "fp16"}, {"arch", "head", "out", "pth", "seed", "enc-depth", "dec-depth"});
  if (a.flag("help") || (!a.get("out") && !a.get("pth"))) {
    std::fprintf(stderr,
                 "usage: regist3r make-random-checkpoint --arch dust3r|regist3r [--head dpt|linear]\n"
                 "         [--out X.safetensors] [--pth X.pth] [--fp16] [--seed N]\n"
                 "  Writes the official architecture (ViT-L encoder 24x1024, 16 heads; ViT-B decoder 12x768,\n"
                 "  12 heads; DPT 256/128/[96,192,384,768]) with random weights: a self-describing\n"
                 "  safetensors (--out) and/or a torch.save-format .pth (--pth).\n"
                 "  --enc-depth/--dec-depth shrink the depths (for quick tests).\n");
    return a.flag("help") ? 0 : 2;
  }
  const std::string arch = a.get_or("arch", "dust3r"), head = a.get_or("head", "dpt");
  if (arch != "dust3r" && arch != "regist3r") throw Error("--arch must be dust3r or regist3r");
  if (head != "dpt" && head != "linear") throw Error("--head must be dpt or linear");
  const int enc_depth = a.get_int("enc-depth", 24), dec_depth = a.get_int("dec-depth", 12);
  const std::string ctor = official_constructor(
      arch == "dust3r" ? ModelDescription::Kind::DUSt3R : ModelDescription::Kind::Regist3R,
      head == "dpt" ? ModelDescription::HeadType::Dpt : ModelDescription::HeadType::Linear, enc_depth, dec_depth);
  const ModelConfig cfg = parse_constructor(ctor);
  const ModelDescription d = describe_config(cfg);
  const bool fp16 = a.flag("fp16");
  Rng rng{uint64_t(a.get_int("seed", 1)) * 0x9e3779b97f4a7c15ull + 1};

  auto t0 = std::chrono::steady_clock::now();
  std::vector<std::pair<std::string, HostTensor>> tensors;
  std::vector<WeightSpec> specs = weight_schema(d);
  specs.push_back({"mask_token", {1, 1, d.dec_embed_dim}, "", WeightLayout::Plain, "extra"});
  for (const WeightSpec& s : specs) {
    int64_t n = 1, fan_in = 1;
    for (int64_t v : s.shape) n *= v;
    for (size_t k = 1; k < s.shape.size(); ++k) fan_in *= s.shape[k];
    // LayerNorm gains 1, biases small, weights uniform in +-1/sqrt(fan_in): finite, sane activations.
    const bool norm = s.name.find("norm") != std::string::npos && s.shape.size() == 1;
    const bool bias = ends_with(s.name, ".bias");
    const float scale = bias ? 0.02f : 1.0f / std::sqrt(float(std::max<int64_t>(fan_in, 1)));
    std::vector<float> v(static_cast<size_t>(n));
    for (auto& x : v) x = norm && !bias ? 1.0f : rng.uniform() * scale;
    if (fp16) {
      std::vector<uint16_t> h(v.size());
      for (size_t i = 0; i < v.size(); ++i) h[i] = float_to_half(v[i]);
      tensors.emplace_back(s.name, HostTensor::from_vector(DType::F16, s.shape, h));
    } else {
      tensors.emplace_back(s.name, HostTensor::from_floats(s.shape, std::move(v)));
    }
  }
  const Checkpoint ckpt = assemble_checkpoint(cfg, ctor, WeightMap(tensors.begin(), tensors.end()), "generated", "memory");
  auto t1 = std::chrono::steady_clock::now();
  std::printf("generated %s (%s head): %lld parameters in %.1f s\n", ckpt.desc.kind_name(), head.c_str(),
              static_cast<long long>(ckpt.desc.param_count), std::chrono::duration<double>(t1 - t0).count());
  if (auto out = a.get("out")) {
    save_checkpoint_safetensors(ckpt, *out, false);
    std::printf("wrote %s\n", out->c_str());
  }
  if (auto pth = a.get("pth")) {
    // Like torch: the DPT's layer_rn.{k} share the storage of layer{k+1}_rn.
    std::vector<std::pair<std::string, HostTensor>> with_aliases(ckpt.weights.begin(), ckpt.weights.end());
    write_pth(*pth, ctor, with_aliases, 0);
    std::printf("wrote %s\n", pth->c_str());
  }
  return 0;
}

}  // namespace
}  // namespace r3::tools

R3_COMMAND("make-random-checkpoint", "write a full-size random-weight checkpoint (benchmarks, load tests)",
           r3::tools::make_random);
