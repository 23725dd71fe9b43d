// `regist3r retrieve` and `reconstruct --affinity asmk` on ../shared/golden/asmk_tiny,
// and the clear errors for broken retrieval inputs (each names the file and the problem).
#include <gtest/gtest.h>

#include <fstream>
#include <iterator>

#include <nlohmann/json.hpp>

#include "model/checkpoint/pth_file.h"
#include "model/checkpoint/pth_writer.h"
#include "model/checkpoint/safetensors.h"
#include "pipeline/geometry/registration_tree.h"
#include "tests/numpy_pickle_fixtures.h"
#include "tests/support/cli_run.h"

namespace r3 {
namespace {

namespace fs = std::filesystem;

test::RunResult run_retrieve(const std::string& args) {
  const auto log = fs::temp_directory_path() / ("r3_retrieve_" + std::to_string(::getpid()) + ".log");
  const std::string cmd = test::regist3r_command() + " retrieve " + args + " > '" + log.string() + "' 2>&1";
  test::RunResult r;
  r.status = std::system(cmd.c_str());
  std::ifstream in(log);
  r.output.assign(std::istreambuf_iterator<char>(in), {});
  fs::remove(log);
  return r;
}

class RetrieveCli : public test::ScratchDirTest {
 protected:
  RetrieveCli() : ScratchDirTest("r3_retrieve_cli_") {}
  std::string images(const std::string& dir, size_t count = 100) {
    auto info = nlohmann::json::parse(std::ifstream(dir + "/case.json"));
    std::string out;
    for (size_t i = 0; i < std::min(count, info["images"].size()); ++i)
      out += " '" + dir + "/" + info["images"][i].get<std::string>() + "'";
    return out;
  }
  std::string write(const std::string& name, const std::vector<std::byte>& b) {
    const std::string p = (tmp_ / name).string();
    std::ofstream(p, std::ios::binary).write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
    return p;
  }
};

TEST_F(RetrieveCli, WritesTheOfficialScores) {
  R3_REQUIRE_GOLDEN(dir, "asmk_tiny");
  const std::string out = (tmp_ / "scores.safetensors").string();
  const auto r = run_retrieve("--retrieval " + dir + "/case_retrieval_trainingfree.pth --output " + out +
                              " --local-features --quiet" + images(dir));
  ASSERT_EQ(r.status, 0) << r.output;
  const auto ours = SafetensorsFile::open(out);
  const auto golden = SafetensorsFile::open(dir + "/expected.safetensors");
  // The local features as the official ones; the scores then within what the
  // tiny codebook's degenerate words allow (see test_retrieval_golden).
  for (int k = 0; k < 10; ++k) {
    const std::string p = std::to_string(k) + "/";
    const auto c = test::compare(ours.at(p + "local_features").to_float(), golden.at(p + "local_features").to_float());
    EXPECT_TRUE(c.within(1e-4)) << k << " " << c.str();
    const auto a = ours.at(p + "token_index").view<int32_t>(), b = golden.at(p + "token_index").view<int32_t>();
    EXPECT_EQ(std::vector<int32_t>(a.begin(), a.end()), std::vector<int32_t>(b.begin(), b.end())) << k;
  }
  const auto s = ours.at("scores").view<double>();
  const auto g = golden.at("scores").to_float();
  ASSERT_EQ(s.size(), g.size());
  double diff = 0, norm = 0;
  for (size_t i = 0; i < s.size(); ++i) {
    diff += (s[i] - g[i]) * (s[i] - g[i]);
    norm += double(g[i]) * g[i];
  }
  EXPECT_LT(std::sqrt(diff / norm), 0.1);
  EXPECT_EQ(ours.at("affinity").view<double>()[0], 1.0);
  EXPECT_EQ(ours.at("3/token_index").shape, golden.at("3/token_index").shape);
  EXPECT_NE(ours.metadata.at("images").find("left01.jpg"), std::string::npos);
}

TEST_F(RetrieveCli, ReconstructWithTheAsmkAffinity) {
  R3_REQUIRE_GOLDEN(dir, "asmk_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  const std::string subset = images(dir, 5);
  const std::string scores = (tmp_ / "scores.safetensors").string();
  ASSERT_EQ(run_retrieve("--quiet --retrieval " + dir + "/case_retrieval_trainingfree.pth --output " + scores + subset).status, 0);
  const auto r = test::run_reconstruct("--quiet --size 224 --export ply --dust3r " + dust3r + " --retrieval " + dir +
                                       "/case_retrieval_trainingfree.pth --output " + (tmp_ / "out").string() + subset);
  ASSERT_EQ(r.status, 0) << r.output;
  // The tree of the run is the one built from the retrieved affinity.
  const auto retrieved = SafetensorsFile::open(scores);
  const auto a = retrieved.at("affinity").view<double>();
  Eigen::MatrixXd affinity(5, 5);
  for (int i = 0; i < 25; ++i) affinity(i / 5, i % 5) = a[size_t(i)];
  const RegistrationTree tree = build_registration_tree(affinity, TreeType::MST, 0, -1, DistancePrecision::Float64);
  const auto scene = SafetensorsFile::open((tmp_ / "out" / "scene.safetensors").string());
  const auto parent = scene.at("parent").view<int32_t>();
  EXPECT_EQ(std::vector<int>(parent.begin(), parent.end()), tree.parent);

  const auto bad = test::run_reconstruct("--quiet --affinity asmk --dust3r " + dust3r + " --output " +
                                         (tmp_ / "out2").string() + subset);
  EXPECT_NE(bad.status, 0);
  EXPECT_NE(bad.output.find("--retrieval"), std::string::npos) << bad.output;
}

TEST_F(RetrieveCli, BrokenInputsAreClearErrors) {
  R3_REQUIRE_GOLDEN(dir, "asmk_tiny");
  const std::string retrieval = dir + "/case_retrieval_trainingfree.pth";
  const std::string one = images(dir, 2), out = " --output " + (tmp_ / "s.safetensors").string();
  auto expect_error = [&](const std::string& args, const std::vector<std::string>& words) {
    const auto r = run_retrieve("--quiet" + out + " " + args + one);
    EXPECT_NE(r.status, 0) << args;
    for (auto& w : words) EXPECT_NE(r.output.find(w), std::string::npos) << args << "\n" << r.output;
    EXPECT_FALSE(fs::exists(tmp_ / "s.safetensors"));
  };
  // A MASt3R checkpoint without encoder tensors, and one missing a single encoder tensor.
  const PthContents backbone = read_pth(dir + "/backbone.pth");
  const std::string no_encoder = (tmp_ / "no_encoder.pth").string();
  write_pth(no_encoder, backbone.constructor, {{"downstream_head1.dpt.head.0.bias", HostTensor::from_floats({2}, {1, 2})}});
  expect_error("--retrieval " + retrieval + " --retrieval-backbone " + no_encoder, {no_encoder, "no encoder tensors"});
  // A backbone that has the tensors retrieval does not use (heads, decoders) is fine.
  std::vector<std::pair<std::string, HostTensor>> fuller(backbone.weights.begin(), backbone.weights.end());
  fuller.emplace_back("downstream_head1.dpt.head.4.weight", HostTensor::from_floats({1, 1, 1, 1}, {1}));
  const std::string full = (tmp_ / "full.pth").string();
  write_pth(full, backbone.constructor, fuller);
  const auto ok = run_retrieve("--quiet" + out + " --retrieval " + retrieval + " --retrieval-backbone " + full + one);
  EXPECT_EQ(ok.status, 0) << ok.output;
  fs::remove(tmp_ / "s.safetensors");
  std::vector<std::pair<std::string, HostTensor>> partial;
  for (auto& [k, t] : backbone.weights)
    if (k != "enc_norm.weight") partial.emplace_back(k, t);
  const std::string lacking = (tmp_ / "lacking.pth").string();
  write_pth(lacking, backbone.constructor, partial);
  expect_error("--retrieval " + retrieval + " --retrieval-backbone " + lacking, {lacking, "enc_norm.weight"});
  // Codebooks: another size than args.nclusters, another dimension than the projector's, hostile, truncated.
  const auto small = write("small.pkl", test::codebook_pickle(32, 32, 112, std::vector<float>(32 * 112, 0.5f)));
  expect_error("--retrieval " + retrieval + " --codebook " + small, {small, "args.nclusters=64"});
  const auto narrow = write("narrow.pkl", test::codebook_pickle(64, 64, 100, std::vector<float>(64 * 100, 0.5f)));
  expect_error("--retrieval " + retrieval + " --codebook " + narrow, {narrow, "dimension 100", "112"});
  PickleEmitter e;
  e.proto(4).global("os", "system").str("touch " + (tmp_ / "pwned").string()).tuple1().reduce().stop();
  const auto hostile = write("hostile.pkl", e.bytes);
  expect_error("--retrieval " + retrieval + " --codebook " + hostile, {hostile, "refusing global 'os.system'"});
  EXPECT_FALSE(fs::exists(tmp_ / "pwned"));
  std::ifstream in(dir + "/case_retrieval_codebook.pkl", std::ios::binary);
  std::vector<char> bytes((std::istreambuf_iterator<char>(in)), {});
  const auto cut = write("cut.pkl", std::vector<std::byte>(reinterpret_cast<std::byte*>(bytes.data()),
                                                           reinterpret_cast<std::byte*>(bytes.data()) + bytes.size() / 2));
  expect_error("--retrieval " + retrieval + " --codebook " + cut, {cut, "pickle error"});
  // A truncated retrieval checkpoint.
  std::ifstream rin(retrieval, std::ios::binary);
  std::vector<char> rbytes((std::istreambuf_iterator<char>(rin)), {});
  const auto rcut = write("cut_trainingfree.pth", std::vector<std::byte>(reinterpret_cast<std::byte*>(rbytes.data()),
                                                                         reinterpret_cast<std::byte*>(rbytes.data()) + rbytes.size() / 2));
  expect_error("--retrieval " + rcut + " --retrieval-backbone " + dir + "/backbone.pth", {rcut});
}

}  // namespace
}  // namespace r3
