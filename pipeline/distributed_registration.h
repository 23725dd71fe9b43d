#pragma once
// Regist3R registration spread over several workers: networks on further
// Vulkan devices of this process (`--device 0,1`) and the other ranks of an
// MPI job (`mpirun -n R regist3r reconstruct ...`). Worker 0 registers the
// levels down to the split (pipeline/distribution/subtree_split.h), then
// every worker registers whole subtrees from their roots' pointmaps, devices
// in threads of their own, ranks from what rank 0 sends them (images, the
// roots' pointmaps and fed-back confidences, the shared target features).
// Each registration needs only its parent, and each sample of a batch is
// computed on its own, so the output is that of one worker (bit for bit on
// identical devices).
#include <vector>

#include "pipeline/reconstruction_steps.h"

namespace r3 {

struct RegistrationWorkers {
  // One Regist3R network per device of this process, each on its own Context
  // with its own weights and workspace; [0] is the network reconstruct() gets.
  std::vector<Regist3RNetwork*> devices;
  // The other ranks of this MPI job take subtrees too (set on rank 0 only).
  bool mpi_ranks = false;
  // Devices here, then ranks 1.. of the job.
  int count() const;
  // Filled by register_distributed: the images each worker registered (in
  // count() order; worker 0's include the levels above the split), summed
  // over the calls of a run.
  std::vector<int> registered;
};

// register_with_regist3r spread over `workers` (with one device and no ranks,
// exactly register_with_regist3r). A failure on any worker is rethrown here,
// naming the device or rank.
int register_distributed(RegistrationWorkers& workers, const std::vector<PreprocessedImage>& images,
                         EncodedImages& encoded, const RegistrationForest& forest,
                         const ReconstructionOptions& options, int batch, const StageFlops& flops,
                         RegisteredPointmaps& maps, double& flops_saved, Progress& progress);

// MPI ranks > 0: registers what rank 0 sends, until rank 0 says the run is over.
void serve_registration_rank(Regist3RNetwork& net);
// Rank 0: tells every other rank that the run is over (safe to call when not
// distributed, and more than once).
void release_registration_ranks();

}  // namespace r3
