// `regist3r forward`: one network call on golden-style inputs.
#include <cstdio>

#include "model/golden_io.h"
#include "model/network_from_checkpoint.h"
#include "runtime/context.h"
#include "tools/args.h"
#include "tools/command.h"

namespace {

int run_forward_cmd(const std::vector<std::string>& argv) {
  r3::tools::Args args(argv, {"help", "intermediates"}, {"model", "inputs", "output", "device", "weights"});
  if (args.flag("help")) {
    std::printf(
        "usage: regist3r forward --model MODEL --inputs IN.safetensors --output OUT.safetensors\n"
        "                        [--intermediates] [--device D] [--weights f32|f16|auto]\n"
        "  Runs DUSt3R (inputs img1, img2 [B,3,H,W]) or Regist3R (img_ref [B,3,H,W], pts_ref [B,H,W,3],\n"
        "  conf_ref [B,H,W], img [B,3,H,W]) as the checkpoint says, and writes pts3d/conf (Regist3R) or\n"
        "  pts3d_1, conf_1, pts3d_2, conf_2 (DUSt3R); --intermediates adds enc, dec_i, head_raw, ...\n"
        "  --weights  device storage of the weight matrices (default f32: the reference computation;\n"
        "             f16 halves the memory, accumulation stays fp32; auto: f16 where the device reads it)\n");
    return 0;
  }
  auto model = r3::load_model(args.required("model"));
  auto inputs = r3::SafetensorsFile::open(args.required("inputs"));
  const std::string out_path = args.required("output");
  r3::ContextOptions opt;
  opt.device = args.get_or("device", "");
  r3::Context ctx(opt);
  auto net = r3::make_network(ctx, model.config, model.lookup(), r3::parse_weight_storage(args.get_or("weights", "f32"), ctx));
  auto out = r3::run_forward(*net, inputs, args.flag("intermediates"));
  std::vector<std::pair<std::string, r3::HostTensor>> list;
  for (auto& name : r3::forward_tensor_order(model.config))
    if (out.count(name)) list.push_back({name, out.at(name)});
  r3::write_safetensors(out_path, list, {{"model", args.required("model")}});
  std::fprintf(stderr, "wrote %zu tensors to %s\n", list.size(), out_path.c_str());
  return 0;
}

}  // namespace

R3_COMMAND("forward", "run DUSt3R or Regist3R on inputs from a safetensors file", run_forward_cmd);
