#include "pipeline/distributed_registration.h"

#include "model/architecture/pointmap_normalization.h"

#include <cstring>
#include <exception>
#include <thread>

#include "core/error.h"
#include "model/architecture/flops.h"
#include "pipeline/distribution/mpi_session.h"
#include "pipeline/distribution/subtree_split.h"
#include "pipeline/distribution/work_packet.h"

namespace r3 {
namespace {

constexpr int kWorkTag = 31, kResultTag = 32;

// levels[d] of `nodes` (given breadth-first) by their depth.
std::vector<std::vector<int>> levels_of(const std::vector<int>& nodes, const std::vector<int>& depth) {
  std::vector<std::vector<int>> levels;
  for (int v : nodes) {
    const size_t d = size_t(depth[size_t(v)]);
    if (levels.size() <= d) levels.resize(d + 1);
    levels[d].push_back(v);
  }
  return levels;
}

std::vector<int32_t> ints_of_double(double v) {
  std::vector<int32_t> out(2);
  std::memcpy(out.data(), &v, sizeof v);
  return out;
}

double double_of_ints(const std::vector<int32_t>& v) {
  if (v.size() != 2) throw Error("work packet: a garbled number");
  double d;
  std::memcpy(&d, v.data(), sizeof d);
  return d;
}

// What rank `rank` needs to register `nodes` from `roots`.
WorkPacket work_for_rank(const std::vector<int>& nodes, const std::vector<int>& roots, const std::vector<int>& depth,
                         const std::vector<int>& parent, const std::vector<PreprocessedImage>& images,
                         const EncodedImages& encoded, const ReconstructionOptions& opt, int batch,
                         const RegisteredPointmaps& maps) {
  WorkPacket p;
  const int n = int(images.size());
  p.add_ints("settings", -1,
             std::vector<int32_t>{batch, opt.conf_feedback == ConfFeedback::Aware ? 0 : 1,
                                  opt.shared_target_encoder ? 1 : 0, images[0].width, images[0].height, n,
                                  int32_t(encoded.grid.h), int32_t(encoded.grid.w)});
  p.add_ints("parent", -1, std::vector<int32_t>(parent.begin(), parent.end()));
  p.add_ints("nodes", -1, std::vector<int32_t>(nodes.begin(), nodes.end()));
  std::vector<int32_t> d;
  for (int v : nodes) d.push_back(depth[size_t(v)]);
  p.add_ints("depths", -1, d);
  p.add_ints("roots", -1, std::vector<int32_t>(roots.begin(), roots.end()));
  for (int r : roots) {
    p.add_floats("image", r, network_input(images[size_t(r)]));
    p.add_floats("pts3d", r, maps.pts3d[size_t(r)]);
    p.add_floats("conf_in", r, maps.conf_in[size_t(r)]);
  }
  for (int v : nodes) {
    p.add_floats("image", v, network_input(images[size_t(v)]));
    if (opt.shared_target_encoder) p.add_floats("features", v, encoded.features[size_t(v)]);
  }
  return p;
}

}  // namespace

int RegistrationWorkers::count() const {
  return int(devices.size()) + (mpi_ranks ? MpiSession::get().size() - 1 : 0);
}

int register_distributed(RegistrationWorkers& workers, const std::vector<PreprocessedImage>& images,
                         EncodedImages& encoded, const RegistrationForest& forest, const ReconstructionOptions& opt,
                         int batch, const StageFlops& flops, RegisteredPointmaps& maps, double& flops_saved,
                         Progress& progress) {
  if (workers.devices.empty()) throw Error("register_distributed: no device");
  const int W = workers.count();
  const size_t to_register = registrations_in(forest.levels);
  // Summed over every call of a run (a keyframe tree, then its forest; the runs of an ensemble).
  if (workers.registered.size() != size_t(W)) workers.registered.assign(size_t(W), 0);
  if (W == 1) {
    workers.registered[0] += int(to_register);
    return register_with_regist3r(*workers.devices[0], images, encoded, forest, opt, batch, flops, maps, flops_saved,
                                  progress);
  }
  progress.begin("Regist3R", to_register);
  const SubtreeSplit split = split_into_subtrees(forest.parent, forest.levels, W);
  for (int w = 0; w < W; ++w) workers.registered[size_t(w)] += int(split.nodes[size_t(w)].size());
  workers.registered[0] += int(split.shared.size());
  int encodings = 0;
  // Down to the split on worker 0.
  encodings += register_levels(*workers.devices[0], images, encoded, forest.parent, levels_of(split.shared, forest.depth),
                               opt, batch, flops, maps, flops_saved, progress);
  // Ranks first (they work while the devices here do), then the devices in threads.
  const int D = int(workers.devices.size());
  MpiSession& mpi = MpiSession::get();
  for (int w = D; w < W; ++w)
    mpi.send(w - D + 1, kWorkTag,
             encode_packet(work_for_rank(split.nodes[size_t(w)], split.subtree_roots[size_t(w)], forest.depth,
                                         forest.parent, images, encoded, opt, batch, maps)));
  std::vector<std::exception_ptr> failed(static_cast<size_t>(D));
  std::vector<double> saved(static_cast<size_t>(D), 0.0);
  std::vector<int> encoded_here(static_cast<size_t>(D), 0);
  auto run_device = [&](int w) {
    try {
      encoded_here[size_t(w)] =
          register_levels(*workers.devices[size_t(w)], images, encoded, forest.parent,
                          levels_of(split.nodes[size_t(w)], forest.depth), opt, batch, flops, maps, saved[size_t(w)], progress);
    } catch (...) {
      failed[size_t(w)] = std::current_exception();
    }
  };
  std::vector<std::thread> threads;
  for (int w = 1; w < D; ++w) threads.emplace_back(run_device, w);
  run_device(0);
  // Results of the ranks, as they come.
  std::string rank_error;
  for (int w = D; w < W; ++w) {
    const int rank = w - D + 1;
    try {
      const WorkPacket r = decode_packet(mpi.receive(rank, kResultTag), "rank " + std::to_string(rank));
      if (r.contains("error")) {
        const auto& e = r.at("error").ints;
        throw Error(std::string(e.begin(), e.end()));
      }
      // A resumed run's subtrees are registered whole again by the ranks (the
      // same numbers); what is already in `maps` is kept. The fed-back
      // confidence is made here, so a resumed run can use any image as a parent.
      for (int v : split.nodes[size_t(w)]) {
        if (maps.has(size_t(v))) continue;
        const std::vector<float>& conf = r.at("conf", v).floats;
        maps.set(size_t(v), r.at("pts3d", v).floats, conf,
                 opt.conf_feedback == ConfFeedback::Aware ? confidence_feedback(conf)
                                                          : std::vector<float>(conf.size(), 1.0f));
      }
      encodings += r.at("encodings").ints.at(0);
      flops_saved += double_of_ints(r.at("flops_saved").ints);
      progress.advance(split.nodes[size_t(w)].size());
    } catch (const Error& e) {
      if (rank_error.empty()) rank_error = "rank " + std::to_string(rank) + ": " + e.what();
    }
  }
  for (auto& t : threads) t.join();
  for (int w = 0; w < D; ++w) {
    if (!failed[size_t(w)]) continue;
    try {
      std::rethrow_exception(failed[size_t(w)]);
    } catch (const OutOfDeviceMemory&) {
      throw;
    } catch (const std::exception& e) {
      throw Error("device " + std::to_string(w) + " (" + workers.devices[size_t(w)]->context().info().name + "): " + e.what());
    }
  }
  if (!rank_error.empty()) throw Error(rank_error);
  for (int w = 0; w < D; ++w) {
    flops_saved += saved[size_t(w)];
    encodings += encoded_here[size_t(w)];
  }
  progress.end();
  return encodings;
}

void serve_registration_rank(Regist3RNetwork& net) {
  MpiSession& mpi = MpiSession::get();
  for (;;) {
    const WorkPacket work = decode_packet(mpi.receive(0, kWorkTag), "rank 0");
    if (work.contains("done")) return;
    WorkPacket result;
    try {
      const auto& s = work.at("settings").ints;
      if (s.size() != 8) throw Error("work packet: garbled settings");
      const int batch = s[0], W = s[3], H = s[4], n = s[5];
      const StageFlops flops = stage_flops(net.config(), H, W);
      ReconstructionOptions opt;
      opt.conf_feedback = s[1] == 0 ? ConfFeedback::Aware : ConfFeedback::Constant;
      opt.shared_target_encoder = s[2] != 0;
      const auto& parent_i = work.at("parent").ints;
      std::vector<int> parent(parent_i.begin(), parent_i.end());
      const auto& nodes_i = work.at("nodes").ints;
      const auto& depth_i = work.at("depths").ints;
      if (int(parent.size()) != n || nodes_i.size() != depth_i.size()) throw Error("work packet: garbled node lists");
      std::vector<int> nodes(nodes_i.begin(), nodes_i.end()), depth(static_cast<size_t>(n), -1);
      for (size_t k = 0; k < nodes.size(); ++k) depth[size_t(nodes[k])] = depth_i[k];
      // The images, pointmaps and features it needs; the others stay empty.
      std::vector<PreprocessedImage> images(static_cast<size_t>(n));
      for (auto& im : images) im.width = W, im.height = H;
      EncodedImages encoded;
      encoded.width = W;
      encoded.height = H;
      encoded.grid = TokenGrid{1, s[6], s[7]};
      encoded.channels = net.config().enc_embed_dim;
      encoded.features = ImageRecords(size_t(n));
      RegisteredPointmaps maps(static_cast<size_t>(n));
      for (int r : work.at("roots").ints) {
        images[size_t(r)].chw = work.at("image", r).floats;
        maps.conf_in.set(size_t(r), work.at("conf_in", r).floats);
        maps.pts3d.set(size_t(r), work.at("pts3d", r).floats);
      }
      for (int v : nodes) {
        images[size_t(v)].chw = work.at("image", v).floats;
        if (opt.shared_target_encoder) encoded.features.set(size_t(v), work.at("features", v).floats);
      }
      Progress quiet(true);
      double saved = 0;
      const int encodings = register_levels(net, images, encoded, parent,
                                            levels_of(nodes, depth), opt, batch, flops, maps, saved, quiet);
      for (int v : nodes) {
        result.add_floats("pts3d", v, maps.pts3d[size_t(v)]);
        result.add_floats("conf", v, maps.conf[size_t(v)]);
      }
      result.add_ints("encodings", -1, std::vector<int32_t>{encodings});
      result.add_ints("flops_saved", -1, ints_of_double(saved));
    } catch (const std::exception& e) {
      // Rank 0 reports it (naming this rank) and ends the run.
      result = WorkPacket{};
      const std::string what = e.what();
      result.add_ints("error", -1, std::vector<int32_t>(what.begin(), what.end()));
    }
    mpi.send(0, kResultTag, encode_packet(result));
  }
}

void release_registration_ranks() {
  MpiSession& mpi = MpiSession::get();
  if (!mpi.distributed() || mpi.rank() != 0) return;
  static bool released = false;
  if (released) return;
  released = true;
  WorkPacket done;
  done.add_ints("done", -1, std::vector<int32_t>{1});
  const auto bytes = encode_packet(done);
  for (int r = 1; r < mpi.size(); ++r) mpi.send(r, kWorkTag, bytes);
}

}  // namespace r3
