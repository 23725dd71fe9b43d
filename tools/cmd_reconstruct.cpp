// `regist3r reconstruct`: unordered images in, cameras and a dense point cloud out.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <optional>

#include "model/network_from_checkpoint.h"
#include "pipeline/distributed_registration.h"
#include "pipeline/distribution/mpi_session.h"
#include "pipeline/image/image_io.h"
#include "pipeline/image_retrieval.h"
#include "pipeline/reconstruction.h"
#include "pipeline/reconstruction_output.h"
#include "pipeline/run/partial_run.h"
#include "pipeline/run/run_manifest.h"
#include "runtime/context.h"
#include "tools/command.h"
#include "tools/flag_set.h"
#include "tools/host_memory.h"
#include "tools/retrieval_flags.h"

namespace r3::tools {
namespace {

// What `regist3r reconstruct` is told: the library's options plus the tool's own.
struct ReconstructSettings {
  std::vector<std::string> images;
  std::string dust3r, output, device;
  std::optional<std::string> regist3r;  // unset: the DUSt3R-dagger baseline
  std::string weights = "auto";
  std::string min_conf_text = "6";  // recorded in the scene metadata as given
  bool overwrite = false, quiet = false, resume = false;
  bool exports_given = false;  // --export given; else all, the viewer left out without three.js
  ReconstructionOptions reconstruction;
  OutputOptions export_options;
  // ASMK retrieval (--affinity asmk): unset affinity = asmk with --retrieval, else normdist.
  std::string affinity;
  RetrievalFiles retrieval;
};

using Flag = FlagSpec<ReconstructSettings>;

const FlagSet<ReconstructSettings>& reconstruct_flags() {
  static const FlagSet<ReconstructSettings> flags(
      "reconstruct", "", "",
      {
          Flag{"images", "DIR|FILE...", "",
               "a folder (files in code-point order) or image files (jpg, png, webp, tif, bmp); image paths may "
               "also follow the flags",
               [](ReconstructSettings& s, const std::string& v) { s.images.push_back(v); }, "", true, true, true},
          Flag{"dust3r", "MODEL", "",
               "DUSt3R checkpoint (.pth, .safetensors or Hugging Face folder): affinity and bootstrap",
               [](ReconstructSettings& s, const std::string& v) { s.dust3r = v; }, "", true},
          Flag{"regist3r", "MODEL", "",
               "Regist3R checkpoint; without it every image is registered with the DUSt3R-dagger baseline "
               "(DUSt3R on parent and child, then a confidence-weighted similarity)",
               [](ReconstructSettings& s, const std::string& v) { s.regist3r = v; }},
          Flag{"output", "DIR", "", "the output folder (written as DIR.partial, renamed when complete)",
               [](ReconstructSettings& s, const std::string& v) { s.output = v; }, "output", true},
          Flag{"size", "512|224", "512", "512 (long side) or 224 (square crops)",
               [](ReconstructSettings& s, const std::string& v) { s.reconstruction.size = parse_int(v); }, "size"},
          Flag{"tree", "mst|spt", "mst", "registration tree: minimum spanning or shortest-path tree",
               [](ReconstructSettings& s, const std::string& v) { s.reconstruction.tree = parse_tree_type(v); },
               "tree"},
          Flag{"compress", "K", "0", "depth-compression passes on the tree",
               [](ReconstructSettings& s, const std::string& v) { s.reconstruction.compress = parse_int(v); },
               "compress"},
          Flag{"root", "I", "argmax of the affinity's column sums", "root image index",
               [](ReconstructSettings& s, const std::string& v) { s.reconstruction.root = parse_int(v); }, "root"},
          Flag{"keyframes", "N", "",
               "hierarchical forest: N keyframes at equidistant positions of the input order (the middle image "
               "of each N-th), registered first as a tree of their own; every other image is registered down the "
               "tree of the keyframe it hangs from (the MST/SPT grown from a virtual node joined to every keyframe)",
               [](ReconstructSettings& s, const std::string& v) { s.reconstruction.keyframes = parse_int(v); },
               "keyframes"},
          Flag{"keyframe-list", "FILE", "", "the keyframes by name instead: one image file name a line ('#' comments)",
               [](ReconstructSettings& s, const std::string& v) { s.reconstruction.keyframe_list = v; },
               "keyframe_list"},
          Flag{"keyframe-pointmaps", "FILE", "a first-level reconstruction of the keyframes",
               "the keyframes' world pointmaps from a safetensors file (pts3d [M,H,W,3], conf [M,H,W], metadata "
               "images; optional focal [1]), such as the scene.safetensors of an earlier run at the same size",
               [](ReconstructSettings& s, const std::string& v) { s.reconstruction.keyframe_pointmaps = v; },
               "keyframe_pointmaps"},
          Flag{"ensemble", "K", "",
               "K-root ensemble: K registrations from the K-medoids (FasterPAM) of 1 - affinity, each down its own "
               "tree from the shared encoder features, the poses fused by the paper's post-optimisation (K = 1: the "
               "usual root)",
               [](ReconstructSettings& s, const std::string& v) { s.reconstruction.ensemble = parse_int(v); },
               "ensemble"},
          Flag{"ensemble-seed", "S", "0", "the K-medoids' random start",
               [](ReconstructSettings& s, const std::string& v) {
                 s.reconstruction.ensemble_seed = uint64_t(parse_count(v));
               },
               "ensemble_seed"},
          Flag{"batch", "N", "measured for this device by `regist3r tune`, else 8",
               "images per network call: encoder passes, reference sides, registrations",
               [](ReconstructSettings& s, const std::string& v) { s.reconstruction.batch = parse_int(v); }, "batch"},
          Flag{"conf-feedback", "aware|constant", "aware",
               "the confidence Regist3R gets back for a parent: aware (c/(1+c)) or constant (ones: the paper's "
               "ablation)",
               [](ReconstructSettings& s, const std::string& v) {
                 s.reconstruction.conf_feedback = parse_conf_feedback(v);
               },
               "conf_feedback"},
          Flag{"focal", "F", "Weiszfeld estimate", "focal length in pixels at the processed resolution",
               [](ReconstructSettings& s, const std::string& v) { s.reconstruction.focal_px = parse_double(v); },
               "focal_px"},
          Flag{"min-conf", "C", "6", "raw confidence threshold for PnP and the exported points",
               [](ReconstructSettings& s, const std::string& v) {
                 s.reconstruction.min_conf = s.export_options.min_conf = parse_double(v);
                 s.min_conf_text = v;
               },
               "min_conf"},
          Flag{"max-points", "N", "all", "subsample the exported point cloud to N points",
               [](ReconstructSettings& s, const std::string& v) { s.export_options.max_points = parse_count(v); }},
          Flag{"export", "LIST", "all",
               "the outputs to write, comma-separated: ply, colmap, json, glb, transforms, viewer "
               "(scene.safetensors is always written; images/ comes with colmap, transforms or viewer)",
               [](ReconstructSettings& s, const std::string& v) {
                 s.export_options.exports = parse_output_formats(v);
                 s.exports_given = true;
               },
               "exports"},
          Flag{"no-consistent-shape", "", "",
               "preprocess each image on its own (fails unless all come out the same size)",
               [](ReconstructSettings& s, const std::string&) { s.reconstruction.consistent_shape = false; },
               "consistent_shape", false, false, false, "drop --no-consistent-shape"},
          Flag{"resume", "", "",
               "continue the interrupted run in DIR.partial (same images, checkpoints and settings: the run "
               "manifest there says what differs otherwise); the output is the one an uninterrupted run writes",
               [](ReconstructSettings& s, const std::string&) { s.resume = true; }, "resume"},
          Flag{"overwrite", "", "", "replace an existing output folder (and discard an interrupted run in DIR.partial)",
               [](ReconstructSettings& s, const std::string&) { s.overwrite = s.export_options.overwrite = true; },
               "overwrite", false, false, false, "pass --overwrite to replace it"},
          Flag{"skip-bad-images", "", "",
               "leave out images that cannot be used (truncated, corrupt, not images, over 200 megapixels) with a "
               "warning and list them in the scene metadata (skipped_images); without it they fail the run",
               [](ReconstructSettings& s, const std::string&) { s.reconstruction.skip_bad_images = true; },
               "skip_bad_images", false, false, false, "pass --skip-bad-images to leave them out"},
          Flag{"quiet", "", "", "no progress and no summary (warnings are still printed)",
               [](ReconstructSettings& s, const std::string&) { s.quiet = true; }},
          Flag{"device", "D[,D...]", "",
               "Vulkan device index or name (`regist3r devices` lists them); several, comma-separated, spread the "
               "registration over them (whole subtrees per device, each with its own weights; the same device may "
               "be named twice). Under mpirun every rank uses its own --device",
               [](ReconstructSettings& s, const std::string& v) { s.device = v; }, "device"},
          Flag{"affinity", "normdist|asmk", "asmk with --retrieval, else normdist",
               "the image affinity the tree is built from: normdist (pooled DUSt3R encoder features) or asmk "
               "(MASt3R retrieval: the official pipeline's default, needs --retrieval)",
               [](ReconstructSettings& s, const std::string& v) {
                 if (v != "normdist" && v != "asmk") throw Error("'" + v + "' is not normdist or asmk");
                 s.affinity = v;
               },
               "affinity"},
          retrieval_checkpoint_flag(&ReconstructSettings::retrieval, /*required=*/false),
          retrieval_backbone_flag(&ReconstructSettings::retrieval),
          codebook_flag(&ReconstructSettings::retrieval),
          Flag{"weights", "auto|f32|f16", "auto: f16 where the device reads float16 texel buffers",
               "device storage of the weight matrices: f32 (the reference computation) or f16 (half the memory); "
               "accumulation is fp32",
               [](ReconstructSettings& s, const std::string& v) { s.weights = v; }, "weights"},
      });
  return flags;
}

// "a, b or c"
std::string either(const std::vector<std::string>& items) {
  std::string out;
  for (size_t i = 0; i < items.size(); ++i)
    out += (i == 0 ? "" : i + 1 == items.size() ? " or " : ", ") + items[i];
  return out;
}

// "0,1" -> {"0", "1"}; "" -> {""} (the default device).
std::vector<std::string> device_list(const std::string& text) {
  std::vector<std::string> out;
  size_t start = 0;
  for (;;) {
    const size_t comma = text.find(',', start);
    out.push_back(text.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  for (const auto& d : out)
    if (d.empty() && out.size() > 1) throw InvalidSetting("device", "empty device name in '" + text + "'");
  return out;
}

// Every rank says the same when an MPI job has no Regist3R checkpoint.
constexpr const char* kMpiNeedsRegist3r =
    "several MPI ranks need --regist3r (the DUSt3R-dagger baseline runs in one process)";

// MPI ranks > 0: the Regist3R network on this rank's device, registering the
// subtrees rank 0 sends until it says the run is over.
int serve_as_registration_rank(const ReconstructSettings& s) {
  MpiSession& mpi = MpiSession::get();
  try {
    if (!s.regist3r) throw Error(kMpiNeedsRegist3r);
    if (device_list(s.device).size() > 1) throw InvalidSetting("device", "one device per MPI rank");
    auto model = load_model(*s.regist3r);
    ContextOptions copt;
    copt.device = s.device;
    Context ctx(copt);
    Regist3RNetwork net(ctx, model.config, model.lookup(), parse_weight_storage(s.weights, ctx));
    serve_registration_rank(net);
  } catch (const std::exception& e) {
    mpi.abort(e.what());
  }
  return 0;
}

// The flags that would make a reconstruction that ran out of memory need less.
std::string out_of_memory_hint(const ReconstructionOutOfMemory& e, WeightStorage storage, const Context& ctx) {
  std::vector<std::string> tries;
  if (e.batch > 1) tries.push_back("--batch " + std::to_string(e.batch / 2));
  if (e.size == 512) tries.push_back("--size 224");
  if (storage == WeightStorage::F32 && ctx.info().f16_texel_buffers) tries.push_back("--weights f16");
  return tries.empty() ? std::string() : " (try " + either(tries) + ")";
}

// What the run's results depend on (run_manifest.h): the input files, the
// checkpoints, and every setting that changes the output. Not in it: the
// --quiet, the output folder, and the batch size, the devices and the ranks:
// they do not change the numbers (the tests check it), so a run that ran out
// of memory can be resumed with a smaller batch; the scene metadata records
// the resumed run's batch and workers, as an uninterrupted run with them would.
RunManifest reconstruct_manifest(const ReconstructSettings& s, const std::vector<std::string>& paths,
                                 const std::string& device_name, WeightStorage storage) {
  const ReconstructionOptions& o = s.reconstruction;
  RunManifest m;
  for (const auto& p : paths) m.images.push_back(describe_image_file(p));
  m.checkpoints.push_back(describe_file(s.dust3r, "dust3r"));
  if (s.regist3r) m.checkpoints.push_back(describe_file(*s.regist3r, "regist3r"));
  if (!s.retrieval.retrieval.empty()) {
    m.checkpoints.push_back(describe_file(s.retrieval.retrieval, "retrieval"));
    const std::string codebook = s.retrieval.codebook.empty() ? codebook_path_for(s.retrieval.retrieval)
                                                              : s.retrieval.codebook;
    m.checkpoints.push_back(describe_file(codebook, "codebook"));
    if (!s.retrieval.backbone.empty()) m.checkpoints.push_back(describe_file(s.retrieval.backbone, "retrieval_backbone"));
  }
  // Files read later in the run: a missing one is an error of its setting (the flag is named).
  for (const auto& [path, setting] : {std::pair{o.keyframe_list, "keyframe_list"}, {o.keyframe_pointmaps, "keyframe_pointmaps"}}) {
    if (path.empty()) continue;
    try {
      m.checkpoints.push_back(describe_file(path, setting));
    } catch (const Error& e) {
      throw InvalidSetting(setting, e.what());
    }
  }
  auto& set = m.settings;
  set["size"] = std::to_string(o.size);
  set["consistent_shape"] = o.consistent_shape ? "true" : "false";
  set["skip_bad_images"] = o.skip_bad_images ? "true" : "false";
  set["tree"] = tree_type_name(o.tree);
  set["compress"] = std::to_string(o.compress);
  set["root"] = std::to_string(o.root);
  set["keyframes"] = o.keyframes ? std::to_string(*o.keyframes) : "";
  set["ensemble"] = o.ensemble ? std::to_string(*o.ensemble) : "";
  set["ensemble_seed"] = std::to_string(o.ensemble_seed);
  set["conf_feedback"] = conf_feedback_name(o.conf_feedback);
  set["focal"] = o.focal_px ? std::to_string(*o.focal_px) : "estimated";
  set["min_conf"] = s.min_conf_text;
  set["max_points"] = std::to_string(s.export_options.max_points);
  std::string exports;
  for (OutputFormat f : s.export_options.exports) exports += std::string(exports.empty() ? "" : ",") + output_format_name(f);
  set["exports"] = exports;
  set["affinity"] = s.affinity;
  set["weights"] = weight_storage_name(storage);
  set["device"] = device_name;  // another device may round differently
  return m;
}

// The output files of `rec` into the run's folder, with the settings recorded in the scene metadata.
void write_outputs(ReconstructSettings& s, const Reconstruction& rec, bool with_regist3r, WeightStorage storage,
                   const Context& ctx, const std::vector<std::unique_ptr<Context>>& extra_contexts,
                   const RegistrationWorkers& workers, const std::string& folder, Progress& progress) {
  const ReconstructionOptions& opt = s.reconstruction;
  MpiSession& mpi = MpiSession::get();
  progress.begin("export");
  OutputOptions& oo = s.export_options;
  oo.settings = {{"dust3r", s.dust3r},
                 {"regist3r", s.regist3r.value_or("")},
                 {"mode", with_regist3r ? "regist3r" : "dust3r-dagger"},
                 {"size", std::to_string(opt.size)},
                 {"tree", tree_type_name(opt.tree)},
                 {"compress", std::to_string(opt.compress)},
                 {"root", std::to_string(world_frame_image(rec))},
                 {"batch", std::to_string(rec.batch)},
                 {"conf_feedback", conf_feedback_name(opt.conf_feedback)},
                 {"min_conf", s.min_conf_text},
                 {"skip_bad_images", opt.skip_bad_images ? "true" : "false"},
                 {"weights", weight_storage_name(storage)},
                 {"affinity", s.affinity},
                 {"retrieval", s.retrieval.retrieval},
                 {"device", ctx.info().name}};
  if (workers.count() > 1) {
    std::string names = ctx.info().name;
    for (auto& c : extra_contexts) names += ", " + c->info().name;
    oo.settings["registration_devices"] = names;
    oo.settings["mpi_ranks"] = std::to_string(mpi.size());
    std::string per;
    for (int c : workers.registered) {
      if (!per.empty()) per += ',';
      per += std::to_string(c);
    }
    oo.settings["registered_per_worker"] = per;  // devices of this process, then ranks 1..
  }
  if (opt.keyframes) oo.settings["keyframes"] = std::to_string(*opt.keyframes);
  if (!opt.keyframe_list.empty()) oo.settings["keyframe_list"] = opt.keyframe_list;
  if (!opt.keyframe_pointmaps.empty()) oo.settings["keyframe_pointmaps"] = opt.keyframe_pointmaps;
  if (opt.ensemble) {
    oo.settings["ensemble"] = std::to_string(*opt.ensemble);
    oo.settings["ensemble_seed"] = std::to_string(opt.ensemble_seed);
  }
  write_reconstruction_files(rec, folder, oo);
  progress.end();

}

int reconstruct_command(const std::vector<std::string>& argv) {
  const auto& flags = reconstruct_flags();
  ReconstructSettings s;
  if (flags.parse(argv, s).help) {
    std::printf("%s", flags.usage().c_str());
    return 0;
  }
  const auto t_start = std::chrono::steady_clock::now();
  MpiSession& mpi = MpiSession::get();
  if (mpi.rank() > 0) return serve_as_registration_rank(s);
  ReconstructionOptions& opt = s.reconstruction;
  // Checked here as well as by the library, so a bad setting fails before the
  // checkpoints (gigabytes) are read.
  opt.check();
  const std::string viewer_skipped = s.exports_given ? "" : s.export_options.skip_viewer_without_three_js();
  s.export_options.check();
  check_output_dir(s.output, s.overwrite);
  if (s.resume && s.overwrite)
    throw InvalidSetting("resume", "--resume continues DIR.partial and --overwrite discards it: give one of them");
  if (s.affinity.empty()) s.affinity = s.retrieval.retrieval.empty() ? "normdist" : "asmk";
  if (s.affinity == "asmk" && s.retrieval.retrieval.empty())
    throw InvalidSetting("affinity", "the asmk affinity needs a retrieval checkpoint (--retrieval RETRIEVAL.pth)");
  if (s.affinity == "normdist" && !s.retrieval.retrieval.empty())
    throw InvalidSetting("affinity", "--retrieval is only used by the asmk affinity");
  const std::string& output = s.output;

  ProgressOptions progress_options;
  progress_options.quiet = s.quiet;
  progress_options.setting_name = [&flags](const std::string& setting) {
    const std::string flag = flags.flag_for(setting);
    return flag.empty() ? "setting " + setting : flag;
  };
  Progress progress(progress_options);
  std::vector<std::string> input_notes;
  const auto paths = resolve_image_inputs(s.images, &input_notes);
  for (const auto& note : input_notes) progress.note(note);
  if (!viewer_skipped.empty()) progress.note(viewer_skipped);
  progress.begin("checkpoints");
  auto dust3r_model = load_model(s.dust3r);
  if (dust3r_model.config.kind != ModelDescription::Kind::DUSt3R)
    throw Error(s.dust3r + " is a Regist3R checkpoint; --dust3r needs a DUSt3R one");
  std::unique_ptr<LoadedModel> regist3r_model;
  if (s.regist3r) {
    regist3r_model = std::make_unique<LoadedModel>(load_model(*s.regist3r));
    if (regist3r_model->config.kind != ModelDescription::Kind::Regist3R)
      throw Error(*s.regist3r + " is a DUSt3R checkpoint; --regist3r needs a Regist3R one");
    check_compatible_networks(dust3r_model.config, regist3r_model->config);
    opt.shared_target_encoder = same_target_encoder(dust3r_model.lookup(), regist3r_model->lookup(), dust3r_model.config);
  }
  progress.end();

  const std::vector<std::string> devices = device_list(s.device);
  if (devices.size() > 1 && !s.regist3r)
    throw InvalidSetting("device", "several devices need --regist3r (the DUSt3R-dagger baseline runs on one device)");
  if (mpi.distributed() && !s.regist3r)
    throw Error(kMpiNeedsRegist3r);
  ContextOptions copt;
  copt.device = devices[0];
  Context ctx(copt);
  const WeightStorage storage = parse_weight_storage(s.weights, ctx);
  // R3_DW overrides the DUSt3R network's weight storage alone (for comparing the two storages' effect).
  const char* dust3r_weights = std::getenv("R3_DW");
  Dust3rNetwork dust3r(ctx, dust3r_model.config, dust3r_model.lookup(),
                       dust3r_weights ? parse_weight_storage(dust3r_weights, ctx) : storage);
  if (s.affinity == "asmk") {
    progress.begin("retrieval checkpoints");
    // float32 weights: the retrieval ranks are sensitive to the encoder's rounding and it runs once per image.
    opt.affinity_source = make_asmk_affinity(std::make_shared<ImageRetrieval>(ctx, s.retrieval, WeightStorage::F32));
    progress.end();
  }
  std::unique_ptr<Regist3RNetwork> regist3r;
  if (regist3r_model)
    regist3r = std::make_unique<Regist3RNetwork>(ctx, regist3r_model->config, regist3r_model->lookup(), storage);
  // Further devices: a context, weights and workspace each.
  std::vector<std::unique_ptr<Context>> extra_contexts;
  std::vector<std::unique_ptr<Regist3RNetwork>> extra_networks;
  RegistrationWorkers workers;
  if (regist3r) {
    workers.devices.push_back(regist3r.get());
    for (size_t d = 1; d < devices.size(); ++d) {
      ContextOptions o;
      o.device = devices[d];
      extra_contexts.push_back(std::make_unique<Context>(o));
      extra_networks.push_back(std::make_unique<Regist3RNetwork>(*extra_contexts.back(), regist3r_model->config,
                                                                 regist3r_model->lookup(), storage));
      workers.devices.push_back(extra_networks.back().get());
    }
    workers.mpi_ranks = mpi.distributed();
  }

  // Per network stage wall times (each stage submitted on its own) for the summary.
  dust3r.set_stage_timing(true);
  if (regist3r) regist3r->set_stage_timing(true);

  // DIR.partial holds the run's per-image results as they are made (bounded
  // host memory; what --resume continues from) and then the exports.
  progress.begin("manifest");
  const RunManifest manifest = reconstruct_manifest(s, paths, ctx.info().name, storage);
  PartialRun run = s.resume ? PartialRun::resume(output, manifest) : PartialRun::start(output, manifest, s.overwrite);
  progress.end();
  if (run.resumed()) progress.note("resuming the interrupted run in " + run.folder());
  opt.results_folder = run.folder();
  Reconstruction rec;
  try {
    try {
      rec = reconstruct(paths, dust3r, regist3r.get(), opt, progress, regist3r ? &workers : nullptr);
    } catch (const ReconstructionOutOfMemory& e) {
      throw Error(e.what() + out_of_memory_hint(e, storage, ctx));
    }
    release_registration_ranks();  // the other ranks' part is done
    write_outputs(s, rec, regist3r != nullptr, storage, ctx, extra_contexts, workers, run.folder(), progress);
    run.finish();
  } catch (const std::exception& e) {
    if (!run.keep_after_failure()) throw;
    const std::string kept = "; what it finished is kept in " + run.folder() + ": run the same command with --resume to continue";
    if (const auto* bad = dynamic_cast<const InvalidSetting*>(&e)) throw InvalidSetting(bad->setting(), e.what() + kept);
    throw Error(e.what() + kept);
  }

  OutputOptions& oo = s.export_options;
  int failed = 0;
  for (auto& p : rec.poses) failed += !p.ok;
  const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  if (!s.quiet) {
    std::fprintf(stderr, "\n%-14s %10s\n", "stage", "seconds");
    for (auto& t : progress.times()) std::fprintf(stderr, "%-14s %10.2f\n", t.stage.c_str(), t.seconds);
    std::fprintf(stderr, "%-14s %10.2f\n", "total", total);
    std::fprintf(stderr, "\n%-28s %10s\n", "network stage", "seconds");
    std::vector<std::pair<std::string, NetworkBase*>> nets = {{"DUSt3R", &dust3r}};
    if (regist3r) nets.push_back({"Regist3R", regist3r.get()});
    for (auto& [net_name, net] : nets) {
      for (auto& [stage, ms] : net->stage_ms())
        std::fprintf(stderr, "%-28s %10.2f\n", (net_name + " " + stage).c_str(), ms / 1e3);
      std::fprintf(stderr, "%-28s %10.2f  (%zu uploads)\n", (net_name + " weight uploads").c_str(),
                   net->weights().upload_seconds(), net->weights().upload_count());
    }
    const std::string left_out =
        rec.skipped_images.empty() ? "" : " (" + std::to_string(rec.skipped_images.size()) + " bad ones left out)";
    const int world = world_frame_image(rec);
    std::string root_text = world >= 0 ? "root " + std::to_string(world) + " (" + rec.images[size_t(world)].name + ")"
                                       : "world of " + opt.keyframe_pointmaps;
    if (!rec.keyframe_source.empty())
      root_text += ", " + std::to_string(rec.forest.roots.size()) + " keyframes (" + rec.keyframe_source + ")";
    if (rec.ensemble)
      root_text += ", ensemble of " + std::to_string(rec.ensemble->roots.size()) + " runs (" +
                   std::to_string(rec.ensemble->iterations) + " iterations, objective " +
                   std::to_string(rec.ensemble->objective) + ")";
    std::fprintf(stderr, "\n%zu images%s, %s, focal %.2f px%s, %d PnP failure(s); %.1f views/min\n",
                 rec.images.size(), left_out.c_str(), root_text.c_str(),
                 rec.focal_px,
                 rec.focal_estimated ? " (estimated)" : "", failed, 60.0 * double(rec.images.size()) / total);
    std::fprintf(stderr, "device %s, %s weights; peak device memory %.0f MiB of %.0f MiB, peak host RSS %.0f MiB\n",
                 ctx.info().name.c_str(), weight_storage_name(storage), double(ctx.peak_allocated_bytes()) / double(1 << 20),
                 double(ctx.heap_budget()) / double(1 << 20), double(peak_rss_bytes()) / double(1 << 20));
    if (rec.flops_saved > 0)
      std::fprintf(stderr, "work saved against the official pipeline: %.1f GFLOP (encoding once, reusing reference sides)\n",
                   rec.flops_saved * 1e-9);
    std::fprintf(stderr, "wrote %s\n", output.c_str());
    if (oo.exports.count(OutputFormat::Viewer))
      std::fprintf(stderr, "viewer: %s (opens from disk in a browser)\n",
                   (std::filesystem::absolute(output) / "viewer.html").string().c_str());
  }
  return 0;
}

int run_reconstruct(const std::vector<std::string>& argv) {
  return reconstruct_flags().run([&] {
    MpiSession& mpi = MpiSession::get();
    if (!mpi.distributed()) return reconstruct_command(argv);
    // In an MPI job a failure on rank 0 ends every rank (they would wait for
    // work forever), naming the rank; nothing is left looking complete.
    try {
      return reconstruct_command(argv);
    } catch (const std::exception& e) {
      mpi.abort(e.what());
    }
  });
}

}  // namespace
}  // namespace r3::tools

R3_COMMAND("reconstruct", "unordered images in, cameras and a dense point cloud out", r3::tools::run_reconstruct);
