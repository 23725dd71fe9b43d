// `regist3r forward`: one network call on golden-style inputs.
#include <cstdio>

#include "model/golden_io.h"
#include "model/network_from_checkpoint.h"
#include "runtime/context.h"
#include "tools/command.h"
#include "tools/flag_set.h"

namespace {

struct ForwardSettings {
  std::string model, inputs, output, device;
  std::string weights = "f32";
  bool intermediates = false;
};

using Flag = r3::tools::FlagSpec<ForwardSettings>;

const r3::tools::FlagSet<ForwardSettings>& forward_flags() {
  static const r3::tools::FlagSet<ForwardSettings> flags(
      "forward", "",
      "Runs DUSt3R (inputs img1, img2 [B,3,H,W]) or Regist3R (img_ref [B,3,H,W], pts_ref [B,H,W,3], conf_ref "
      "[B,H,W], img [B,3,H,W]) as the checkpoint says, and writes pts3d/conf (Regist3R) or pts3d_1, conf_1, "
      "pts3d_2, conf_2 (DUSt3R).",
      {
          Flag{"model", "MODEL", "", "the checkpoint (.pth, .safetensors or Hugging Face folder)",
               [](ForwardSettings& s, const std::string& v) { s.model = v; }, "", true},
          Flag{"inputs", "IN.safetensors", "", "the input tensors",
               [](ForwardSettings& s, const std::string& v) { s.inputs = v; }, "", true},
          Flag{"output", "OUT.safetensors", "", "where the outputs are written",
               [](ForwardSettings& s, const std::string& v) { s.output = v; }, "", true},
          Flag{"intermediates", "", "", "also write enc, dec_i, head_raw, ...",
               [](ForwardSettings& s, const std::string&) { s.intermediates = true; }},
          r3::tools::device_flag(&ForwardSettings::device),
          Flag{"weights", "f32|f16|auto", "f32: the reference computation",
               "device storage of the weight matrices: f16 halves the memory, accumulation stays fp32; auto: f16 "
               "where the device reads it",
               [](ForwardSettings& s, const std::string& v) { s.weights = v; }, "weights"},
      });
  return flags;
}

int forward_command(const std::vector<std::string>& argv) {
  ForwardSettings s;
  if (forward_flags().parse(argv, s).help) {
    std::printf("%s", forward_flags().usage().c_str());
    return 0;
  }
  auto model = r3::load_model(s.model);
  auto inputs = r3::SafetensorsFile::open(s.inputs);
  const std::string& out_path = s.output;
  r3::ContextOptions opt;
  opt.device = s.device;
  r3::Context ctx(opt);
  const auto storage = r3::parse_weight_storage(s.weights, ctx);
  auto net = r3::make_network(ctx, model.config, model.lookup(), storage);
  r3::TensorMap out;
  try {
    out = r3::run_forward(*net, inputs, s.intermediates);
  } catch (const r3::OutOfDeviceMemory& e) {
    const bool f16_helps = storage == r3::WeightStorage::F32 && ctx.info().f16_texel_buffers;
    throw r3::Error(std::string(e.what()) + (f16_helps ? " (try --weights f16)" : ""));
  }
  std::vector<std::pair<std::string, r3::HostTensor>> list;
  for (auto& name : r3::forward_tensor_order(model.config))
    if (out.count(name)) list.push_back({name, out.at(name)});
  // The device and weight storage that ran, for the record (and the tests of
  // --device / REGIST3R_DEVICE and --weights).
  r3::write_safetensors(out_path, list,
                        {{"model", s.model}, {"device", ctx.info().name}, {"weights", r3::weight_storage_name(storage)}});
  std::fprintf(stderr, "wrote %zu tensors to %s\n", list.size(), out_path.c_str());
  return 0;
}

int run_forward_cmd(const std::vector<std::string>& argv) {
  return forward_flags().run([&] { return forward_command(argv); });
}

}  // namespace

R3_COMMAND("forward", "run DUSt3R or Regist3R on inputs from a safetensors file", run_forward_cmd);
