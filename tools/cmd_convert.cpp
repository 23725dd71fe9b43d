// regist3r convert IN OUT.safetensors [--fp16]: a self-describing safetensors file.
#include <cstdio>

#include "model/checkpoint/checkpoint.h"
#include "tools/args.h"
#include "tools/command.h"

namespace r3::tools {
namespace {

int convert(const std::vector<std::string>& argv) {
  Args a(argv, {"help", "fp16"}, {});
  if (a.flag("help") || a.positional().size() != 2) {
    std::fprintf(stderr,
                 "usage: regist3r convert IN OUT.safetensors [--fp16]\n"
                 "  IN: a .pth, .safetensors or Hugging Face folder. OUT holds the weights and, in its\n"
                 "  __metadata__, the constructor and model description, so it loads on its own.\n"
                 "  --fp16  store floating-point weights as float16\n");
    return a.flag("help") ? 0 : 2;
  }
  const Checkpoint in = load_checkpoint(a.positional()[0]);
  const std::string& out = a.positional()[1];
  save_checkpoint_safetensors(in, out, a.flag("fp16"));
  const Checkpoint back = load_checkpoint(out);  // proves the file stands on its own
  std::printf("%s: %s, %lld parameters%s\n", out.c_str(), back.desc.kind_name(),
              static_cast<long long>(back.desc.param_count), a.flag("fp16") ? ", float16" : "");
  return 0;
}

}  // namespace
}  // namespace r3::tools

R3_COMMAND("convert", "write a checkpoint as self-describing safetensors (optionally float16)", r3::tools::convert);
