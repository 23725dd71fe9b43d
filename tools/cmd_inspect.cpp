// regist3r inspect MODEL: what a checkpoint is, without running it.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <map>
#include <set>

#include "model/architecture/model_description.h"
#include "model/architecture/weight_schema.h"
#include "model/checkpoint/checkpoint.h"
#include "tools/command.h"
#include "tools/flag_set.h"

namespace r3::tools {
namespace {

std::string number_str(double v) {  // 1 rather than 1.0, as the constructors write it
  if (std::isfinite(v) && v == std::floor(v) && std::abs(v) < 1e15) return std::to_string(int64_t(v));
  return config_float(v).repr();
}

std::string mode_str(const std::string& mode, double lo, double hi) {
  return "('" + mode + "', " + number_str(lo) + ", " + number_str(hi) + ")";
}

std::string with_commas(int64_t n) {
  std::string s = std::to_string(n), out;
  for (size_t i = 0; i < s.size(); ++i) {
    if (i && (s.size() - i) % 3 == 0) out.push_back(',');
    out.push_back(s[i]);
  }
  return out;
}

struct InspectSettings {
  bool json = false, read_all = false, tensors = false;
};

const FlagSet<InspectSettings>& inspect_flags() {
  using Flag = FlagSpec<InspectSettings>;
  static const FlagSet<InspectSettings> flags(
      "inspect", "MODEL",
      "MODEL: a .pth (torch.save), a .safetensors, or a Hugging Face folder (config.json + model.safetensors). "
      "Prints the model kind, constructor, dims, parameter counts and dtypes.",
      {Flag{"json", "", "", "print the model description as JSON only",
            [](InspectSettings& s, const std::string&) { s.json = true; }},
       Flag{"read-all", "", "", "also read every weight byte (prints a checksum; for load measurements)",
            [](InspectSettings& s, const std::string&) { s.read_all = true; }},
       Flag{"tensors", "", "",
            "also list the weight table: every tensor the architecture reads, with its shape, residency stage and "
            "device layout",
            [](InspectSettings& s, const std::string&) { s.tensors = true; }}});
  return flags;
}

int inspect(const std::vector<std::string>& argv) {
  InspectSettings s;
  const auto parsed = inspect_flags().parse(argv, s);
  if (parsed.help || parsed.positional.size() != 1) {
    std::fprintf(stderr, "%s", inspect_flags().usage().c_str());
    return parsed.help ? 0 : 2;
  }
  const Checkpoint c = load_checkpoint(parsed.positional[0]);
  const ModelDescription& d = c.desc;
  if (s.json) {
    std::printf("%s\n", d.to_json().c_str());
    return 0;
  }
  std::printf("file:         %s (%s)\n", c.source_path.c_str(), c.format.c_str());
  std::printf("model:        %s\n", d.kind_name());
  std::printf("constructor:  %s\n", c.constructor.c_str());
  std::printf("encoder:      %d blocks, width %d, %d heads (head dim %d), mlp %d, patch %d, RoPE base %g\n",
              d.enc_depth, d.enc_embed_dim, d.enc_num_heads, d.enc_head_dim(), d.enc_mlp_dim, d.patch_size,
              double(d.rope_base));
  std::printf("decoder:      %d blocks, width %d, %d heads (head dim %d), mlp %d\n", d.dec_depth, d.dec_embed_dim,
              d.dec_num_heads, d.dec_head_dim(), d.dec_mlp_dim);
  if (d.kind == ModelDescription::Kind::Regist3R)
    std::printf("reference:    %d input channels (RGB, XYZ, confidence), %d ref decoder blocks\n", d.ref_in_channels,
                d.dec_depth - 1);
  if (d.head_type == ModelDescription::HeadType::Dpt)
    std::printf("head:         dpt x%zu, feature_dim %d, head.0 %d, last_dim %d, layer_dims [%d, %d, %d, %d], "
                "hooks [%d, %d, %d, %d], %d output channels\n",
                d.head_prefixes().size(), d.dpt_feature_dim, d.dpt_head_mid_dim, d.dpt_last_dim, d.dpt_layer_dims[0],
                d.dpt_layer_dims[1], d.dpt_layer_dims[2], d.dpt_layer_dims[3], d.dpt_hooks()[0], d.dpt_hooks()[1],
                d.dpt_hooks()[2], d.dpt_hooks()[3], d.head_out_channels);
  else
    std::printf("head:         linear x%zu, %d output channels\n", d.head_prefixes().size(), d.head_out_channels);
  std::printf("depth_mode:   %s\n", mode_str(d.depth_mode, d.depth_min, d.depth_max).c_str());
  std::printf("conf_mode:    %s\n", d.has_conf ? mode_str(d.conf_mode, d.conf_min, d.conf_max).c_str() : "None");
  std::printf("img_size:     %d x %d (training size)\n", d.img_size[0], d.img_size[1]);
  std::printf("parameters:   %s\n", with_commas(d.param_count).c_str());
  for (auto& [part, n] : d.part_params) std::printf("  %-12s %s\n", part.c_str(), with_commas(n).c_str());

  // Dtypes and tensors outside the architecture (aliases counted once by data pointer).
  std::set<std::string> used;
  for (auto& s : weight_schema(d)) {
    used.insert(s.name);
    if (auto twin = dpt_alias_of(s.name); !twin.empty()) used.insert(twin);
  }
  std::map<std::string, std::pair<int, int64_t>> dtypes;
  std::set<const std::byte*> seen;
  std::vector<std::string> unused;
  size_t bytes = 0;
  for (auto& [k, t] : c.weights) {
    if (!seen.insert(t.data).second && t.nbytes) continue;
    auto& e = dtypes[dtype_name(t.dtype)];
    ++e.first;
    e.second += t.numel();
    bytes += t.nbytes;
    if (!used.count(k)) unused.push_back(k);
  }
  std::string ds;
  for (auto& [n, e] : dtypes) ds += (ds.empty() ? "" : ", ") + n + " (" + std::to_string(e.first) + " tensors)";
  std::printf("dtypes:       %s\n", ds.c_str());
  std::printf("tensors:      %zu names, %s bytes of weights\n", c.weights.size(), with_commas(int64_t(bytes)).c_str());
  if (!unused.empty()) {
    std::string u;
    for (size_t i = 0; i < unused.size() && i < 6; ++i) u += (i ? ", " : "") + unused[i];
    if (unused.size() > 6) u += ", ...";
    std::printf("not used:     %zu (%s)\n", unused.size(), u.c_str());
  }
  if (s.tensors) {
    std::printf("weight table: name, shape, stage, layout\n");
    for (auto& w : weight_schema(d))
      std::printf("  %-56s %-20s %-18s %s\n", w.name.c_str(), shape_string(w.shape).c_str(), w.stage.c_str(),
                  weight_layout_name(w.layout));
  }
  if (s.read_all) {
    uint64_t sum = 0;
    for (auto& [k, t] : c.weights) {
      uint64_t h = 1469598103934665603ull;
      const auto* b = reinterpret_cast<const uint64_t*>(t.data);
      size_t n = t.nbytes / 8;
      for (size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ull;
      for (size_t i = n * 8; i < t.nbytes; ++i) h = (h ^ uint64_t(t.data[i])) * 1099511628211ull;
      sum += h;
    }
    std::printf("checksum:     %016llx (every weight byte read)\n", static_cast<unsigned long long>(sum));
    // Mapped file pages count in RSS but are clean page cache; the heap is RssAnon.
    std::ifstream status("/proc/self/status");
    for (std::string line; std::getline(status, line);)
      if (line.rfind("RssAnon:", 0) == 0 || line.rfind("RssFile:", 0) == 0) std::printf("memory:       %s\n", line.c_str());
  }
  return 0;
}

}  // namespace
}  // namespace r3::tools

R3_COMMAND("inspect", "describe a checkpoint (.pth, .safetensors or Hugging Face folder)", r3::tools::inspect);
