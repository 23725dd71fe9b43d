#pragma once
// The encoder of a MASt3R checkpoint (AsymmetricMASt3R, catmlp+dpt head), the
// backbone of MASt3R's retrieval: only patch_embed, enc_blocks and enc_norm
// are used (the same ViT as DUSt3R's encoder). Tensors it does not need
// (decoders, heads, or none of them at all) are ignored; a missing or
// misshapen encoder tensor is an error naming the file and the key.
#include <memory>
#include <string>

#include "model/architecture/model_description.h"
#include "model/checkpoint/checkpoint.h"
#include "model/networks.h"

namespace r3 {

struct EncoderCheckpoint {
  std::string path;
  std::string constructor;   // args.model as recorded
  ModelDescription desc;     // encoder fields are what counts (kind DUSt3R, linear head: not run)
  WeightMap weights;         // the encoder tensors
};

// Reads a torch .pth of AsymmetricMASt3R (or AsymmetricCroCo3DStereo: the
// encoder is the same). Throws r3::Error naming the file.
std::shared_ptr<EncoderCheckpoint> load_encoder_checkpoint(const std::string& path);

// The encoder alone on the device: encode() as NetworkBase.
class EncoderNetwork : public NetworkBase {
 public:
  EncoderNetwork(Context& ctx, std::shared_ptr<const EncoderCheckpoint> ckpt,
                 WeightStorage storage = WeightStorage::F32);

 private:
  std::shared_ptr<const EncoderCheckpoint> ckpt_;
};

}  // namespace r3
