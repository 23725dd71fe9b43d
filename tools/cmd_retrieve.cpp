// `regist3r retrieve`: MASt3R's ASMK image retrieval alone: the score matrix of
// every image (query) against every image (database), as the official
// Retriever computes it, written to a safetensors file.
#include <cstdio>
#include <nlohmann/json.hpp>

#include "model/checkpoint/safetensors.h"
#include "pipeline/image/image_io.h"
#include "pipeline/image_retrieval.h"
#include "runtime/context.h"
#include "tools/command.h"
#include "tools/flag_set.h"
#include "tools/host_memory.h"
#include "tools/retrieval_flags.h"

namespace r3::tools {
namespace {

struct RetrieveSettings {
  std::vector<std::string> images;
  RetrievalFiles files;
  std::string output, device, weights = "f32";
  bool local_features = false, quiet = false;
};

using Flag = FlagSpec<RetrieveSettings>;

const FlagSet<RetrieveSettings>& retrieve_flags() {
  static const FlagSet<RetrieveSettings> flags(
      "retrieve", "", "",
      {
          Flag{"images", "DIR|FILE...", "", "a folder (files in code-point order) or image files; paths may also follow the flags",
               [](RetrieveSettings& s, const std::string& v) { s.images.push_back(v); }, "", true, true, true},
          retrieval_checkpoint_flag(&RetrieveSettings::files, /*required=*/true),
          retrieval_backbone_flag(&RetrieveSettings::files),
          codebook_flag(&RetrieveSettings::files),
          Flag{"output", "FILE.safetensors", "",
               "where to write `scores` [N, N] float64 (query i against image j), `affinity` (the diagonal set "
               "to 1) and the image names (metadata `images`)",
               [](RetrieveSettings& s, const std::string& v) { s.output = v; }, "", true},
          Flag{"local-features", "", "",
               "also write each image's k/local_features [nfeat, D], k/attention [nfeat], k/token_index [nfeat]",
               [](RetrieveSettings& s, const std::string&) { s.local_features = true; }},
          Flag{"quiet", "", "", "no progress and no summary",
               [](RetrieveSettings& s, const std::string&) { s.quiet = true; }},
          device_flag(&RetrieveSettings::device),
          Flag{"weights", "auto|f32|f16", "f32", "device storage of the encoder's weight matrices",
               [](RetrieveSettings& s, const std::string& v) { s.weights = v; }, "weights"},
      });
  return flags;
}

HostTensor doubles(const Eigen::MatrixXd& m) {
  std::vector<double> v(size_t(m.size()));
  for (Eigen::Index i = 0; i < m.rows(); ++i)
    for (Eigen::Index j = 0; j < m.cols(); ++j) v[size_t(i * m.cols() + j)] = m(i, j);
  return HostTensor::from_vector(DType::F64, {m.rows(), m.cols()}, v);
}

int retrieve_command(const std::vector<std::string>& argv) {
  const auto& flags = retrieve_flags();
  RetrieveSettings s;
  if (flags.parse(argv, s).help) {
    std::printf("%s", flags.usage().c_str());
    return 0;
  }
  Progress progress(s.quiet);
  std::vector<std::string> notes;
  const auto paths = resolve_image_inputs(s.images, &notes);
  for (auto& n : notes) progress.note(n);
  ContextOptions copt;
  copt.device = s.device;
  Context ctx(copt);
  progress.begin("checkpoints");
  ImageRetrieval retrieval(ctx, s.files, parse_weight_storage(s.weights, ctx));
  progress.end();
  const RetrievalResult r = retrieval.run(paths, progress);

  std::vector<std::pair<std::string, HostTensor>> out = {{"scores", doubles(r.scores)},
                                                         {"affinity", doubles(asmk_affinity(r.scores))}};
  if (s.local_features)
    for (size_t k = 0; k < r.local.size(); ++k) {
      const auto& f = r.local[k];
      const std::string p = std::to_string(k) + "/";
      out.emplace_back(p + "local_features",
                       HostTensor::from_floats({f.features.rows(), f.features.cols()},
                                               std::vector<float>(f.features.data(), f.features.data() + f.features.size())));
      out.emplace_back(p + "attention", HostTensor::from_floats({int64_t(f.attention.size())}, f.attention));
      out.emplace_back(p + "token_index", HostTensor::from_vector(DType::I32, {int64_t(f.token_index.size())}, f.token_index));
    }
  nlohmann::json names = r.names;
  write_safetensors(s.output, out,
                    {{"images", names.dump()},
                     {"retrieval", s.files.retrieval},
                     {"backbone", retrieval.backbone_path()},
                     {"codebook", retrieval.codebook().source_path}});
  if (!s.quiet)
    std::fprintf(stderr,
                 "%zu images, %d features each at most, codebook %d x %d; encoder %.2f s, head %.2f s, ASMK %.2f s; "
                 "peak host RSS %.0f MiB\nwrote %s\n",
                 r.names.size(), retrieval.head().features_for(1 << 30), retrieval.codebook().size,
                 retrieval.codebook().dim, r.encode_seconds, r.head_seconds, r.asmk_seconds,
                 double(peak_rss_bytes()) / double(1 << 20), s.output.c_str());
  return 0;
}

int run_retrieve(const std::vector<std::string>& argv) {
  return retrieve_flags().run([&] { return retrieve_command(argv); });
}

}  // namespace
}  // namespace r3::tools

R3_COMMAND("retrieve", "MASt3R ASMK image retrieval: the score matrix of every image against every image",
           r3::tools::run_retrieve);
