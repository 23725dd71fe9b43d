// regist3r convert IN OUT.safetensors [--fp16]: a self-describing safetensors file.
#include <cstdio>

#include "model/checkpoint.h"
#include "tools/command.h"
#include "tools/flag_set.h"

namespace r3::tools {
namespace {

struct ConvertSettings {
  bool fp16 = false;
};

const FlagSet<ConvertSettings>& convert_flags() {
  static const FlagSet<ConvertSettings> flags(
      "convert", "IN OUT.safetensors",
      "IN: a .pth, .safetensors or Hugging Face folder. OUT holds the weights and, in its __metadata__, the "
      "constructor and model description, so it loads on its own.",
      {FlagSpec<ConvertSettings>{"fp16", "", "", "store floating-point weights as float16",
                                 [](ConvertSettings& s, const std::string&) { s.fp16 = true; }}});
  return flags;
}

int convert(const std::vector<std::string>& argv) {
  ConvertSettings s;
  const auto parsed = convert_flags().parse(argv, s);
  if (parsed.help || parsed.positional.size() != 2) {
    std::fprintf(stderr, "%s", convert_flags().usage().c_str());
    return parsed.help ? 0 : 2;
  }
  const Checkpoint in = load_checkpoint(parsed.positional[0]);
  const std::string& out = parsed.positional[1];
  save_checkpoint_safetensors(in, out, s.fp16);
  const Checkpoint back = load_checkpoint(out);  // proves the file stands on its own
  std::printf("%s: %s, %lld parameters%s\n", out.c_str(), back.desc.kind_name(),
              static_cast<long long>(back.desc.param_count), s.fp16 ? ", float16" : "");
  return 0;
}

}  // namespace
}  // namespace r3::tools

R3_COMMAND("convert", "write a checkpoint as self-describing safetensors (optionally float16)", r3::tools::convert);
