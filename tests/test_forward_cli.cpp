// `regist3r forward` through the binary on a golden case.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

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
    EXPECT_TRUE(cmp.within(1e-4)) << name << ": " << cmp.str();
  }
  fs::remove(out);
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
