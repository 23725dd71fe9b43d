// regist3r make-random-checkpoint: full-size official-architecture checkpoints
// with random weights, for load measurements and benchmarks.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <optional>

#include "model/architecture/model_config.h"
#include "model/architecture/model_description.h"
#include "model/architecture/weight_schema.h"
#include "model/checkpoint/checkpoint.h"
#include "model/checkpoint/pth_writer.h"
#include "model/checkpoint/safetensors.h"
#include "tools/command.h"
#include "tools/flag_set.h"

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

struct RandomCheckpointSettings {
  std::string arch = "dust3r", head = "dpt";
  std::optional<std::string> out, pth;
  bool fp16 = false, tiny = false;
  int seed = 1, enc_depth = 24, dec_depth = 12;

  void check() const {
    if (arch != "dust3r" && arch != "regist3r")
      throw InvalidSetting("arch", "architecture '" + arch + "' must be dust3r or regist3r");
    if (head != "dpt" && head != "linear") throw InvalidSetting("head", "head '" + head + "' must be dpt or linear");
  }
};

const FlagSet<RandomCheckpointSettings>& random_checkpoint_flags() {
  using S = RandomCheckpointSettings;
  using Flag = FlagSpec<S>;
  static const FlagSet<S> flags(
      "make-random-checkpoint", "",
      "Writes the official architecture (ViT-L encoder 24x1024, 16 heads; ViT-B decoder 12x768, 12 heads; DPT "
      "256/128/[96,192,384,768]) with random weights: a self-describing safetensors (--out) and/or a "
      "torch.save-format .pth (--pth).",
      {
          Flag{"arch", "dust3r|regist3r", "dust3r", "the network",
               [](S& s, const std::string& v) { s.arch = v; }, "arch"},
          Flag{"head", "dpt|linear", "dpt", "the heads", [](S& s, const std::string& v) { s.head = v; }, "head"},
          Flag{"out", "X.safetensors", "", "write a self-describing safetensors file",
               [](S& s, const std::string& v) { s.out = v; }},
          Flag{"pth", "X.pth", "", "write a torch.save-format file", [](S& s, const std::string& v) { s.pth = v; }},
          Flag{"fp16", "", "", "store the weights as float16", [](S& s, const std::string&) { s.fp16 = true; }},
          Flag{"seed", "N", "1", "random seed", [](S& s, const std::string& v) { s.seed = parse_int(v); }},
          Flag{"enc-depth", "N", "24", "encoder blocks (fewer for quick tests)",
               [](S& s, const std::string& v) { s.enc_depth = parse_int(v); }},
          Flag{"dec-depth", "N", "12", "decoder blocks (fewer for quick tests)",
               [](S& s, const std::string& v) { s.dec_depth = parse_int(v); }},
          Flag{"tiny", "", "",
               "a tiny architecture instead of the official one (encoder 4x96, 4 heads; decoder 4x64, 4 heads; "
               "linear head; --enc-depth/--dec-depth ignored): a few MB that reconstruct a handful of small images "
               "in seconds on a CPU, to try the pipeline (random weights: the geometry means nothing)",
               [](S& s, const std::string&) { s.tiny = true; }},
      });
  return flags;
}

int make_random_command(const std::vector<std::string>& argv) {
  RandomCheckpointSettings s;
  const bool help = random_checkpoint_flags().parse(argv, s).help;
  if (help || (!s.out && !s.pth)) {
    std::fprintf(stderr, "%s", random_checkpoint_flags().usage().c_str());
    return help ? 0 : 2;
  }
  s.check();
  const std::string& arch = s.arch;
  const std::string head = s.tiny ? "linear" : s.head;
  const int enc_depth = s.enc_depth, dec_depth = s.dec_depth;
  const ModelDescription::Kind kind = arch == "dust3r" ? ModelDescription::Kind::DUSt3R : ModelDescription::Kind::Regist3R;
  // The tiny architecture: the official constructor with small widths and a linear head.
  const std::string ctor =
      s.tiny ? std::string(kind == ModelDescription::Kind::DUSt3R ? "AsymmetricCroCo3DStereo" : "Regist3R") +
                   "(pos_embed='RoPE100', patch_embed_cls='ManyAR_PatchEmbed', img_size=(512, 512), "
                   "head_type='linear', output_mode='pts3d', depth_mode=('exp', -inf, inf), conf_mode=('exp', 1, inf), "
                   "enc_embed_dim=96, enc_depth=4, enc_num_heads=4, dec_embed_dim=64, dec_depth=4, dec_num_heads=4)"
             : official_constructor(kind, head == "dpt" ? ModelDescription::HeadType::Dpt : ModelDescription::HeadType::Linear,
                                    enc_depth, dec_depth);
  const ModelConfig cfg = parse_constructor(ctor);
  const ModelDescription d = describe_config(cfg);
  const bool fp16 = s.fp16;
  Rng rng{uint64_t(s.seed) * 0x9e3779b97f4a7c15ull + 1};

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
  if (const auto& out = s.out) {
    save_checkpoint_safetensors(ckpt, *out, false);
    std::printf("wrote %s\n", out->c_str());
  }
  if (const auto& pth = s.pth) {
    // Like torch: the DPT's layer_rn.{k} share the storage of layer{k+1}_rn.
    std::vector<std::pair<std::string, HostTensor>> with_aliases(ckpt.weights.begin(), ckpt.weights.end());
    write_pth(*pth, ctor, with_aliases, 0);
    std::printf("wrote %s\n", pth->c_str());
  }
  return 0;
}

int make_random(const std::vector<std::string>& argv) {
  return random_checkpoint_flags().run([&] { return make_random_command(argv); });
}

}  // namespace
}  // namespace r3::tools

R3_COMMAND("make-random-checkpoint", "write a full-size random-weight checkpoint (benchmarks, load tests)",
           r3::tools::make_random);
