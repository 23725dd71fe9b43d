#pragma once
// A loaded network checkpoint: what it is (description, constructor) and its
// weights, keyed by their PyTorch names, in PyTorch layout and their stored
// dtype (F32, or F16/BF16), as views into the mapped file wherever possible.
//
// Sources: an official torch.save .pth (zip; read with a restricted unpickler,
// nothing is executed), a .safetensors written by `regist3r convert` (the
// description is in its __metadata__) or with a Hugging Face config.json beside
// it, or a Hugging Face model folder (config.json + model.safetensors).
#include <map>
#include <string>

#include "core/host_tensor.h"
#include "model/architecture/model_config.h"
#include "model/architecture/model_description.h"

namespace r3 {

struct Checkpoint {
  ModelDescription desc;
  ModelConfig config;        // the parsed constructor
  std::string constructor;   // as recorded (args.model), or rebuilt from config.json
  WeightMap weights;         // every tensor of the file (extras such as mask_token included)
  std::string source_path;
  std::string format;        // "pth", "safetensors" or "hf"

  // Throws r3::Error naming the key (and the file) if absent. Both names of the
  // DPT's aliased pair scratch.layer{k}_rn / scratch.layer_rn.{k-1} resolve.
  const HostTensor& weight(const std::string& key) const;
  bool has(const std::string& key) const { return weights.count(key) != 0; }
};

Checkpoint load_checkpoint(const std::string& path);

// Completes a checkpoint from parsed parts: adds the aliases the official
// loaders imply (the other name of each DPT layer_rn pair; DUSt3R's dec_blocks2
// from dec_blocks when absent; Regist3R's head.4 cut to its output channels),
// then derives and validates the description. Used by load_checkpoint and by
// tools that build checkpoints in memory.
Checkpoint assemble_checkpoint(ModelConfig config, std::string constructor, WeightMap weights,
                               std::string source_path, std::string format);

// The other name of a DPT scratch.layer{k}_rn / scratch.layer_rn.{k-1} key, or "".
std::string dpt_alias_of(const std::string& key);

// Metadata keys of our safetensors files.
inline constexpr const char* kMetaConstructor = "regist3r.constructor";
inline constexpr const char* kMetaDescription = "regist3r.description";

// Writes a self-describing safetensors file (constructor and description in
// __metadata__). Each aliased pair is written once. With `fp16`, floating-point
// weights are stored as float16 (round to nearest even).
void save_checkpoint_safetensors(const Checkpoint& ckpt, const std::string& path, bool fp16);

}  // namespace r3
