#pragma once
// The two networks, on the device:
//  - Dust3rNetwork (AsymmetricCroCo3DStereo): shared encoder for both views,
//    two decoders updating simultaneously, one dec_norm, two heads.
//  - Regist3RNetwork: a 7-channel reference encoder with its own decoder
//    blocks, a target encoder and decoder that cross-attends block i to
//    reference output i, one head; inference normalisation of the reference
//    pointmap and de-normalisation of the output.
// Weights are uploaded once, activations come from a reused workspace. Besides
// the plain forward there is the reuse API the pipeline needs: encode an image
// once, compute a reference side once, register many targets in one batch.
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "model/architecture/model_description.h"
#include "model/architecture/pointmap_normalization.h"
#include "model/device_weights.h"
#include "model/heads.h"
#include "model/vit_encoder.h"
#include "model/workspace.h"

namespace r3 {

using TensorMap = std::map<std::string, HostTensor>;

HostTensor download_host(const DeviceTensor& t, std::vector<int64_t> shape);

// Throws r3::Error unless the networks can run `d`: head counts dividing the
// widths, dec_depth > 9 for a DPT head, and the public output modes (depth
// ('exp', -inf, inf), confidence ('exp', 1, inf)).
void require_runnable(const ModelDescription& d);

class NetworkBase {
 public:
  NetworkBase(Context& ctx, const ModelDescription& cfg, WeightLookup lookup, WeightStorage storage = WeightStorage::F32);
  const ModelDescription& config() const { return cfg_; }
  Context& context() { return ctx_; }
  size_t weight_bytes() const { return weights_.total_bytes(); }
  DeviceWeights& weights() { return weights_; }
  // Frees the device memory this network holds (weights, packed layouts
  // included, and workspace); the next call uploads what it needs again.
  void release_device_memory() {
    weights_.release_all();
    ws_.clear();
  }
  size_t workspace_bytes() const { return ws_.bytes(); }
  TokenGrid grid(int64_t batch, int64_t H, int64_t W) const;  // checks H, W multiples of the patch size

  // Target encoder (patch_embed, enc_blocks, enc_norm): img [B,3,H,W] -> [B*N, enc_dim].
  DeviceTensor encode(const DeviceTensor& img);
  DeviceTensor upload_image(const HostTensor& img, const char* label);  // [B,3,H,W] float

  // Stage timing for benchmarks: when on, each stage (target encoder,
  // reference encoder, reference decoder, target decoder, head) is submitted
  // on its own and its wall time accumulated here.
  void set_stage_timing(bool on) { stage_timing_ = on; }
  std::map<std::string, double>& stage_ms() { return stage_ms_; }
  // Per-dispatch GPU times of every call while on (benchmarks: where the time goes).
  void set_profiling(bool on) { profiling_ = on; }
  std::vector<DispatchTiming>& profile() { return profile_; }

 protected:
  // A network of only some of the architecture's tensors (the MASt3R encoder
  // of retrieval): `rows` are registered instead of the whole weight table.
  NetworkBase(Context& ctx, const ModelDescription& cfg, WeightLookup lookup, WeightStorage storage,
              const std::vector<WeightSpec>& rows);

  // One timed part of a stage, recorded on the stage's command stream.
  struct StagePart {
    std::string timing_name;  // its entry in stage_ms()
    std::function<void(CommandStream&)> record;
  };
  // Runs a stage: makes the weight groups resident (activations that outgrow
  // the estimate may evict other groups, never these), records the parts in
  // order on one command stream and waits for the device. With stage timing
  // on, each part is submitted on its own and its wall time accumulated.
  void run_stage(const std::vector<std::string>& groups, const std::vector<StagePart>& parts);

  bool stage_timing_ = false;
  bool profiling_ = false;
  std::vector<DispatchTiming> profile_;
  std::map<std::string, double> stage_ms_;
  Context& ctx_;
  ModelDescription cfg_;
  DeviceWeights weights_;
  Workspace ws_;
};

class Dust3rNetwork : public NetworkBase {
 public:
  Dust3rNetwork(Context& ctx, const ModelDescription& cfg, WeightLookup lookup, WeightStorage storage = WeightStorage::F32);
  // img1, img2: [B,3,H,W]. Outputs pts3d_1, conf_1, pts3d_2, conf_2; with
  // `intermediates` also enc_1, enc_2, dec1_i, dec2_i, head_raw_1, head_raw_2.
  TensorMap forward(const HostTensor& img1, const HostTensor& img2, bool intermediates = false);
  // The same from already encoded views ([B*N, enc_dim] each, from encode()).
  TensorMap forward_encoded(const DeviceTensor& enc1, const DeviceTensor& enc2, const TokenGrid& grid,
                            bool intermediates = false);
};

// The reference side of Regist3R for one batch of references: the decoder
// inputs R[0..D-1] (R[0] = decoder_embed_ref(F_ref), R[j+1] = dec_blocks_ref[j](R[j])).
struct ReferenceSide {
  TokenGrid grid;
  std::vector<DeviceTensor> layers;           // D tensors [B*N, dec_dim]
  std::vector<PointmapNormalization> norms;   // per sample: the reference normalisation (m, s)
  DeviceTensor input;                         // ref_input_normalized [B,7,H,W] (kept for intermediates)
  DeviceTensor enc;                           // enc_ref [B*N, enc_dim]
  // Sample `i` as a batch of one (views into the same buffers).
  ReferenceSide sample(int64_t i) const;
};

class Regist3RNetwork : public NetworkBase {
 public:
  Regist3RNetwork(Context& ctx, const ModelDescription& cfg, WeightLookup lookup, WeightStorage storage = WeightStorage::F32);

  // img_ref [B,3,H,W], pts_ref [B,H,W,3] (world frame), conf_ref [B,H,W], img [B,3,H,W].
  // Outputs pts3d [B,H,W,3] (world frame), conf [B,H,W]; with `intermediates`
  // also ref_input_normalized, enc_ref, enc, dec_0..dec_D, head_raw.
  TensorMap forward(const HostTensor& img_ref, const HostTensor& pts_ref, const HostTensor& conf_ref,
                    const HostTensor& img, bool intermediates = false);

  // Reuse API. The reference side of a batch of references.
  ReferenceSide reference_side(const HostTensor& img_ref, const HostTensor& pts_ref, const HostTensor& conf_ref);
  // Registers B targets (encoded with encode(), each [N, enc_dim]) against B
  // reference sides of batch 1 (one per target; the same side may repeat).
  TensorMap register_targets(const std::vector<const ReferenceSide*>& refs, const std::vector<DeviceTensor>& targets,
                             bool intermediates = false);
};

}  // namespace r3
