#include "pipeline/pointmap_registrar.h"

#include "pipeline/distributed_registration.h"

namespace r3 {

NetworkRegistrar::NetworkRegistrar(Dust3rNetwork& dust3r, Regist3RNetwork* regist3r,
                                   const std::vector<PreprocessedImage>& images, EncodedImages& encoded,
                                   const ReconstructionOptions& options, int batch, Reconstruction& stats,
                                   Progress& progress, RegistrationWorkers* workers)
    : dust3r_(dust3r),
      regist3r_(regist3r),
      images_(images),
      encoded_(encoded),
      options_(options),
      batch_(batch),
      stats_(stats),
      progress_(progress),
      workers_(workers),
      flops_(stage_flops(dust3r.config(), images[0].height, images[0].width)) {}

void NetworkRegistrar::bootstrap(int root, int partner, RegisteredPointmaps& maps) {
  bootstrap_root(dust3r_, encoded_, root, partner, flops_, maps, stats_.flops_saved, progress_);
}

void NetworkRegistrar::register_down(const RegistrationForest& forest, RegisteredPointmaps& maps) {
  if (!regist3r_) {
    register_with_dust3r_dagger(dust3r_, encoded_, forest, batch_, maps, progress_);
    return;
  }
  // Regist3R's stages need the heap; DUSt3R uploads its weights again if a
  // later bootstrap (another tree of an ensemble) needs them.
  dust3r_.release_device_memory();
  stats_.shared_target_encoder = options_.shared_target_encoder;
  stats_.regist3r_target_encodings +=
      workers_ ? register_distributed(*workers_, images_, encoded_, forest, options_, batch_, flops_, maps,
                                      stats_.flops_saved, progress_)
               : register_with_regist3r(*regist3r_, images_, encoded_, forest, options_, batch_, flops_, maps,
                                        stats_.flops_saved, progress_);
}

}  // namespace r3
