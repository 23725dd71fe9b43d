#pragma once
// The weights and constructor string of a torch.save checkpoint (zip format):
// `<archive>/data.pkl` is read with the restricted unpickler, every tensor is a
// view into its `<archive>/data/<key>` storage (copied only when it is not
// contiguous or not aligned), and only the `model` entry is taken as weights.
#include <map>
#include <string>
#include <vector>

#include "core/host_tensor.h"
#include "model/architecture/model_config.h"
#include "model/checkpoint/pth_zip.h"

namespace r3 {

struct PthContents {
  std::map<std::string, HostTensor> weights;  // ckpt['model'] (or the top level if it is the state dict)
  std::string constructor;                    // ckpt['args'].model, empty if absent
  std::vector<std::string> top_level_keys;    // 'model', 'args', 'epoch', 'optimizer', ...
  std::string archive_name;                   // the zip's top folder ("archive" in newer PyTorch)
  // ckpt['args'] (an argparse.Namespace or a dict): its fields whose values are
  // Python literals (None, bool, int, float, str, tuples/lists of these), in
  // pickle order; other fields are left out. Empty without 'args'.
  std::vector<std::pair<std::string, ConfigValue>> args;
};

PthContents read_pth(const std::string& path);
PthContents read_pth(const ZipArchive& zip);

}  // namespace r3
