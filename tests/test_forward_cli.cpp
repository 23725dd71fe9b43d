// `regist3r forward` through the binary on a golden case.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>

#include "model/checkpoint/safetensors.h"
#include "tests/support/golden.h"

namespace fs = std::filesystem;
using namespace r3;

namespace {

TEST(ForwardCli, WritesGoldenNamedOutputs) {
  R3_REQUIRE_GOLDEN(dir, "dust3r_tiny");
  auto out = fs::temp_directory_path() / ("r3_forward_" + std::to_string(::getpid()) + ".safetensors");
  std::string cmd = r3::test::regist3r_command() + " forward --intermediates --model '" + dir + "/model.pth' --inputs '" +
                    dir + "/inputs.safetensors' --output '" + out.string() + "' 2>/dev/null";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  auto got = SafetensorsFile::open(out.string());
  auto expected = SafetensorsFile::open(dir + "/expected.safetensors");
  for (const char* name : {"pts3d_1", "conf_1", "pts3d_2", "conf_2", "enc_1", "dec2_10"}) {
    auto cmp = r3::test::compare(got.at(name).to_float(), expected.at(name).to_float());
    EXPECT_TRUE(cmp.within(r3::test::kNetworkF32RelTolerance, r3::test::kNetworkF32CenteredTolerance)) << name << ": " << cmp.str();
  }
  fs::remove(out);
}

// Regist3R inputs (img_ref, pts_ref, conf_ref, img): the outputs and the
// intermediates the README lists, against the official ones. Bound: that of
// the network goldens (test_network_golden).
TEST(ForwardCli, Regist3RInputsGiveTheOfficialOutputs) {
  R3_REQUIRE_GOLDEN(dir, "regist3r_tiny");
  auto out = fs::temp_directory_path() / ("r3_forward_r3_" + std::to_string(::getpid()) + ".safetensors");
  std::string cmd = r3::test::regist3r_command() + " forward --intermediates --model '" + dir + "/model.pth' --inputs '" +
                    dir + "/inputs.safetensors' --output '" + out.string() + "' 2>/dev/null";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  auto got = SafetensorsFile::open(out.string());
  auto expected = SafetensorsFile::open(dir + "/expected.safetensors");
  EXPECT_EQ(got.metadata.at("weights"), "f32");  // forward's default: the reference computation
  for (const char* name : {"pts3d", "conf", "enc", "enc_ref", "ref_input_normalized", "dec_0", "head_raw"}) {
    ASSERT_TRUE(got.has(name)) << name;
    auto cmp = r3::test::compare(got.at(name).to_float(), expected.at(name).to_float());
    EXPECT_TRUE(cmp.within(r3::test::kNetworkF32RelTolerance, r3::test::kNetworkF32CenteredTolerance)) << name << ": " << cmp.str();
  }
  fs::remove(out);
}

// --weights f16 stores the weight matrices as float16: the outputs move (it
// is not silently f32) but stay within the f16 bound of the network goldens.
TEST(ForwardCli, Float16Weights) {
  R3_REQUIRE_GOLDEN(dir, "dust3r_tiny");
  const std::string base = fs::temp_directory_path() / ("r3_forward_f16_" + std::to_string(::getpid()));
  std::map<std::string, SafetensorsFile> runs;
  for (const char* weights : {"f32", "f16"}) {
    const std::string out = base + weights + ".safetensors";
    std::string cmd = r3::test::regist3r_command() + " forward --weights " + weights + " --model '" + dir +
                      "/model.pth' --inputs '" + dir + "/inputs.safetensors' --output '" + out + "' 2>/dev/null";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    runs.emplace(weights, SafetensorsFile::open(out));
    fs::remove(out);
  }
  auto expected = SafetensorsFile::open(dir + "/expected.safetensors");
  EXPECT_EQ(runs.at("f16").metadata.at("weights"), "f16");
  for (const char* name : {"pts3d_1", "conf_1", "pts3d_2", "conf_2"}) {
    const auto f16 = runs.at("f16").at(name).to_float();
    EXPECT_NE(f16, runs.at("f32").at(name).to_float()) << name << ": f16 storage gave the f32 outputs";
    auto cmp = r3::test::compare(f16, expected.at(name).to_float());
    EXPECT_TRUE(cmp.within(r3::test::kNetworkF16Tolerance)) << name << ": " << cmp.str();
  }
}

TEST(ForwardCli, MissingInputIsNamed) {
  R3_REQUIRE_GOLDEN(dir, "dust3r_tiny");
  auto log = fs::temp_directory_path() / ("r3_forward_err_" + std::to_string(::getpid()));
  auto out = log.string() + ".safetensors";
  // Regist3R inputs for a DUSt3R model: img1 is missing.
  R3_REQUIRE_GOLDEN(rin, "regist3r_tiny/inputs.safetensors");
  std::string cmd = r3::test::regist3r_command() + " forward --model '" + dir + "/model.pth' --inputs '" + rin +
                    "' --output '" + out + "' > '" + log.string() + "' 2>&1";
  EXPECT_NE(std::system(cmd.c_str()), 0);
  std::ifstream in(log);
  std::string text((std::istreambuf_iterator<char>(in)), {});
  EXPECT_NE(text.find("no tensor named 'img"), std::string::npos) << text;  // img1 or img2, both absent
  EXPECT_FALSE(fs::exists(out));
  fs::remove(log);
}

}  // namespace
