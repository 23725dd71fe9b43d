#pragma once
// What turns a registration tree or forest into world pointmaps: the networks
// (NetworkRegistrar: DUSt3R bootstrap, then Regist3R or the DUSt3R-dagger
// baseline), or in tests an oracle with exact geometry. The drivers of the
// keyframe forest and the ensemble (reconstruction_forest.h,
// reconstruction_ensemble.h) only talk to this interface.
#include <vector>

#include "model/architecture/flops.h"
#include "model/networks.h"
#include "pipeline/geometry/registration_forest.h"
#include "pipeline/reconstruction.h"
#include "pipeline/reconstruction_steps.h"

namespace r3 {

class PointmapRegistrar {
 public:
  virtual ~PointmapRegistrar() = default;
  // The world pointmap of `root` from the pair (root, partner): the world is
  // the root's camera frame; its feedback confidence is all ones.
  virtual void bootstrap(int root, int partner, RegisteredPointmaps& maps) = 0;
  // Every node of `forest` but its roots from its parent, the roots' pointmaps
  // (and feedback confidences) already in `maps`.
  virtual void register_down(const RegistrationForest& forest, RegisteredPointmaps& maps) = 0;
};

// The networks on encoded images. Work statistics (flops saved, Regist3R's own
// target encodings) accumulate in `stats`.
class NetworkRegistrar : public PointmapRegistrar {
 public:
  // `regist3r` null: the DUSt3R-dagger baseline. `images`, `encoded` and
  // `options` must outlive the registrar; each call opens its own progress stage.
  // `workers`, when given, spread the Regist3R registrations over several
  // devices and MPI ranks (distributed_registration.h; devices[0] is `regist3r`).
  NetworkRegistrar(Dust3rNetwork& dust3r, Regist3RNetwork* regist3r, const std::vector<PreprocessedImage>& images,
                   EncodedImages& encoded, const ReconstructionOptions& options, int batch,
                   Reconstruction& stats, Progress& progress, RegistrationWorkers* workers = nullptr);
  void bootstrap(int root, int partner, RegisteredPointmaps& maps) override;
  void register_down(const RegistrationForest& forest, RegisteredPointmaps& maps) override;

 private:
  Dust3rNetwork& dust3r_;
  Regist3RNetwork* regist3r_;
  const std::vector<PreprocessedImage>& images_;
  EncodedImages& encoded_;
  const ReconstructionOptions& options_;
  int batch_;
  Reconstruction& stats_;
  Progress& progress_;
  RegistrationWorkers* workers_;
  StageFlops flops_;
};

}  // namespace r3
