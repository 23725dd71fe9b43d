// Settings that check themselves: each check() rejects each bad value with a
// message naming the setting and the value (and no command-line flag), and
// the tool's flag table (tools/flag_set.h) parses, documents and points errors
// at the flag behind a setting.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>

#include "model/networks.h"
#include "model/random_weights.h"
#include "pipeline/reconstruction.h"
#include "pipeline/reconstruction_output.h"
#include "tests/support/errors.h"
#include "tests/support/golden.h"
#include "tests/support/tiny_networks.h"
#include "tests/support/vulkan_env.h"
#include "tools/flag_set.h"

namespace fs = std::filesystem;
using namespace r3;
using r3::test::error_of;

namespace {

// Runs `f`, which must throw InvalidSetting of `setting` whose message holds
// every one of `needles` and no flag.
void expect_invalid(const std::function<void()>& f, const std::string& setting,
                    const std::vector<std::string>& needles) {
  try {
    f();
    ADD_FAILURE() << "no error for " << setting;
  } catch (const InvalidSetting& e) {
    const std::string m = e.what();
    EXPECT_EQ(e.setting(), setting) << m;
    for (auto& n : needles) EXPECT_NE(m.find(n), std::string::npos) << "'" << n << "' not in: " << m;
    EXPECT_EQ(m.find("--"), std::string::npos) << "the library names no flags: " << m;
  }
}

TEST(ReconstructionOptionsCheck, DefaultsPass) {
  EXPECT_NO_THROW(ReconstructionOptions().check());
  EXPECT_NO_THROW(OutputOptions().check());
  ReconstructionOptions o;
  o.size = 224, o.compress = 2, o.root = 3, o.batch = 1, o.focal_px = 300.0, o.min_conf = 1.5;
  EXPECT_NO_THROW(o.check());
}

TEST(ReconstructionOptionsCheck, EachBadValueIsNamed) {
  auto bad = [](const std::function<void(ReconstructionOptions&)>& change) {
    ReconstructionOptions o;
    change(o);
    return [o] { o.check(); };
  };
  expect_invalid(bad([](auto& o) { o.size = 300; }), "size", {"image size 300", "512 or 224"});
  expect_invalid(bad([](auto& o) { o.compress = -1; }), "compress", {"compression passes -1", ">= 0"});
  expect_invalid(bad([](auto& o) { o.batch = 0; }), "batch", {"batch size 0", ">= 1"});
  expect_invalid(bad([](auto& o) { o.batch = -3; }), "batch", {"batch size -3"});
  expect_invalid(bad([](auto& o) { o.focal_px = 0.0; }), "focal_px", {"focal length 0 px", "positive"});
  expect_invalid(bad([](auto& o) { o.focal_px = -2.5; }), "focal_px", {"focal length -2.5 px"});
  expect_invalid(bad([](auto& o) { o.focal_px = std::nan(""); }), "focal_px", {"focal length"});
  expect_invalid(bad([](auto& o) { o.min_conf = std::nan(""); }), "min_conf", {"confidence threshold", "not a number"});
}

TEST(ReconstructionOptionsCheck, ConfFeedbackNames) {
  EXPECT_EQ(parse_conf_feedback("aware"), ConfFeedback::Aware);
  EXPECT_EQ(parse_conf_feedback("constant"), ConfFeedback::Constant);
  EXPECT_STREQ(conf_feedback_name(ConfFeedback::Constant), "constant");
  expect_invalid([] { parse_conf_feedback("ones"); }, "conf_feedback", {"'ones'", "aware or constant"});
}

TEST(OutputOptionsCheck, EachBadValueIsNamed) {
  OutputOptions o;
  o.min_conf = std::nan("");
  expect_invalid([o] { o.check(); }, "min_conf", {"not a number"});
  const fs::path dir = fs::temp_directory_path() / ("r3_options_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  expect_invalid([] { check_output_dir("", false); }, "output", {"empty"});
  expect_invalid([&] { check_output_dir((dir / "a" / "b").string(), false); }, "output", {"parent folder"});
  fs::create_directories(dir);
  expect_invalid([&] { check_output_dir(dir.string(), false); }, "overwrite", {dir.string(), "exists"});
  EXPECT_NO_THROW(check_output_dir(dir.string(), true));
  { std::ofstream(dir / "file") << "x"; }
  expect_invalid([&] { check_output_dir((dir / "file").string(), true); }, "output", {"not a folder"});
  fs::remove_all(dir);
}

TEST(CompatibleNetworks, EncoderSizesMustMatch) {
  const ModelDescription d = ModelDescription::official(ModelDescription::Kind::DUSt3R);
  ModelDescription r = ModelDescription::official(ModelDescription::Kind::Regist3R);
  EXPECT_NO_THROW(check_compatible_networks(d, r));
  for (auto change : std::vector<std::function<void(ModelDescription&)>>{
           [](ModelDescription& c) { c.enc_depth = 12; }, [](ModelDescription& c) { c.enc_embed_dim = 768; },
           [](ModelDescription& c) { c.patch_size = 8; }}) {
    ModelDescription other = r;
    change(other);
    try {
      check_compatible_networks(d, other);
      ADD_FAILURE() << "no error";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("model sizes do not match"), std::string::npos) << e.what();
    }
  }
}

// Out of device memory inside reconstruct(): the library says which batch
// size of which images did not fit, names no flag, and hands the facts over.
class ReconstructionMemory : public r3::test::VulkanTest {};

TEST_F(ReconstructionMemory, OutOfMemoryCarriesTheBatchAndSize) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  const ModelDescription cfg = r3::test::tiny_description(ModelDescription::Kind::DUSt3R);
  RandomWeights random(cfg);
  Dust3rNetwork net(ctx(), cfg, random.lookup());
  ReconstructionOptions opt;
  opt.size = 224;
  opt.batch = 2;
  Progress progress(true);
  const std::vector<std::string> paths = {images + "/left01.jpg", images + "/left02.jpg", images + "/left03.jpg"};
  ctx().set_memory_limit(ctx().allocated_bytes() + (size_t(64) << 10));
  try {
    reconstruct(paths, net, nullptr, opt, progress);
    ADD_FAILURE() << "no error";
  } catch (const ReconstructionOutOfMemory& e) {
    const std::string m = e.what();
    std::printf("[ message  ] %s\n", m.c_str());
    EXPECT_EQ(e.batch, 2);
    EXPECT_EQ(e.size, 224);
    EXPECT_NE(m.find("batch size 2 of 224x224 images does not fit in device memory"), std::string::npos) << m;
    EXPECT_EQ(m.find("--"), std::string::npos) << "the library names no flags: " << m;
  }
  ctx().set_memory_limit(0);
}

// A flag table as a command declares one.
struct DemoSettings {
  int count = 3;
  std::vector<std::string> files;
  std::string mode = "fast";
  bool verbose = false;
  void check() const {
    if (count < 1) throw InvalidSetting("count", "count " + std::to_string(count) + " must be >= 1");
    if (mode == "broken") throw InvalidSetting("mode", "mode broken does not work");
  }
};

const tools::FlagSet<DemoSettings>& demo_flags() {
  using Flag = tools::FlagSpec<DemoSettings>;
  static const tools::FlagSet<DemoSettings> flags(
      "demo", "", "Does a demonstration.",
      {
          Flag{"file", "PATH", "", "an input file; paths may also follow the flags",
               [](DemoSettings& s, const std::string& v) { s.files.push_back(v); }, "", true, true, true},
          Flag{"count", "N", "3", "how many times",
               [](DemoSettings& s, const std::string& v) { s.count = tools::parse_int(v); }, "count"},
          Flag{"mode", "fast|slow", "fast", "the speed", [](DemoSettings& s, const std::string& v) { s.mode = v; },
               "mode", false, false, false, "pick --mode fast"},
          Flag{"verbose", "", "", "say more", [](DemoSettings& s, const std::string&) { s.verbose = true; }},
      });
  return flags;
}

TEST(FlagSet, UsageListsEveryDeclaredFlagWithValueAndDefault) {
  const std::string u = demo_flags().usage();
  EXPECT_EQ(u.rfind("usage: regist3r demo --file PATH [--count N] [--mode fast|slow] [--verbose]\n", 0), 0u) << u;
  for (const auto& f : demo_flags().flags()) {
    const std::string entry = "\n  --" + f.name + (f.value_name.empty() ? "" : " " + f.value_name);
    EXPECT_NE(u.find(entry), std::string::npos) << entry << " not in:\n" << u;
    if (!f.default_text.empty()) {
      EXPECT_NE(u.find("(default: " + f.default_text + ")"), std::string::npos) << u;
    }
  }
  EXPECT_NE(u.find("\n  --help"), std::string::npos) << u;
  EXPECT_NE(u.find("Does a demonstration."), std::string::npos) << u;
  for (auto pos = u.find('\n'), prev = size_t(0); pos != std::string::npos; prev = pos + 1, pos = u.find('\n', prev))
    EXPECT_LE(pos - prev, 100u) << "line wider than 100 columns in:\n" << u;
}

TEST(FlagSet, ParsesEveryForm) {
  DemoSettings s;
  auto p = demo_flags().parse({"--file", "a", "b", "--count=5", "--count", "7", "--verbose", "--file=c", "--", "d"}, s);
  EXPECT_FALSE(p.help);
  EXPECT_TRUE(p.positional.empty());  // they went to --file, after the flagged values
  EXPECT_EQ(s.files, (std::vector<std::string>{"a", "c", "b", "--", "d"}));
  EXPECT_EQ(s.count, 7);  // the last one wins
  EXPECT_TRUE(s.verbose);
  EXPECT_EQ(s.mode, "fast");  // untouched: the struct's default
}

TEST(FlagSet, HelpStoresNothing) {
  DemoSettings s;
  EXPECT_TRUE(demo_flags().parse({"--count", "abc", "--help"}, s).help);
  EXPECT_EQ(s.count, 3);
  EXPECT_TRUE(s.files.empty());  // and the required --file is not asked for
}

TEST(FlagSet, ErrorsNameTheFlag) {
  auto parse = [](std::vector<std::string> argv) {
    return error_of([&] {
      DemoSettings s;
      demo_flags().parse(argv, s);
    });
  };
  EXPECT_EQ(parse({"--file", "a", "--colour", "red"}), "unknown option --colour");
  EXPECT_EQ(parse({"--file", "a", "--count"}), "option --count needs a value");
  EXPECT_EQ(parse({"--file", "a", "--verbose=1"}), "option --verbose takes no value");
  EXPECT_EQ(parse({"--count", "2"}), "missing required option --file");
  EXPECT_EQ(parse({"--file", "a", "--count", "2x"}), "option --count: '2x' is not an integer");
}

TEST(FlagSet, SettingErrorsGetTheFlagHint) {
  const auto& flags = demo_flags();
  auto run_with = [&](std::vector<std::string> argv) {
    return error_of([&] {
      flags.run([&] {
        DemoSettings s;
        flags.parse(argv, s);
        s.check();
        return 0;
      });
    });
  };
  EXPECT_EQ(run_with({"x", "--count", "0"}), "option --count: count 0 must be >= 1");
  EXPECT_EQ(run_with({"x", "--mode", "broken"}), "mode broken does not work (pick --mode fast)");
  EXPECT_EQ(run_with({"x"}), "");
  // A setting no flag fills keeps the library's words.
  EXPECT_EQ(flags.explain(InvalidSetting("colour", "colour red is not known")), "colour red is not known");
}

}  // namespace
