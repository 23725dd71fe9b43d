#pragma once
// Golden-case access and the comparison measures of ../shared/golden/README.md.
// Golden tests read REGIST3R_GOLDEN_DIR (default ../shared/golden beside the
// checkout); when the data are missing they skip with a message, except under
// CI=true, where they fail.
#include <gtest/gtest.h>

#include <span>
#include <string>

namespace r3::test {

std::string golden_dir();
bool in_ci();
// Path of a file or folder under the golden dir; empty if it does not exist.
std::string golden_path(const std::string& rel);

// The `regist3r` binary as the command-line tests start it: under
// REGIST3R_VALIDATION=fatal, so any Vulkan validation message fails the run
// (a non-zero exit with the message) instead of only being printed.
inline std::string regist3r_command() { return std::string("REGIST3R_VALIDATION=fatal ") + REGIST3R_BINARY; }

struct Comparison {
  double rel = 0;           // ||out - exp|| / ||exp||
  double rel_centered = 0;  // ||out - exp|| / ||exp - mean(exp)||
  double max_abs = 0;
  bool finite = true;       // no NaN/Inf in out
  size_t count = 0;
  std::string str() const;
  bool within(double tol) const { return finite && rel <= tol && rel_centered <= tol; }
  bool within(double rel_tol, double centered_tol) const {
    return finite && rel <= rel_tol && rel_centered <= centered_tol;
  }
};

// Bounds of the network goldens (test_network_golden, test_forward_cli),
// about 10x what is reached. Measured over every output and intermediate of
// the five cases (lavapipe, Mesa 22.3): relative error at most 9.3e-7
// (regist3r_realhead_fp16 head_raw), centred at most 7.8e-6 (the nearly
// constant confidence of regist3r_tiny_portrait_b2); with float16 weight
// storage at most 2.6e-3 by either measure (regist3r_tiny), held to 1e-2.
inline constexpr double kNetworkF32RelTolerance = 1e-5;
inline constexpr double kNetworkF32CenteredTolerance = 1e-4;
inline constexpr double kNetworkF16Tolerance = 1e-2;
Comparison compare(std::span<const float> out, std::span<const float> expected);

}  // namespace r3::test

// Resolves `var` to the golden path `rel`, or skips (outside CI) / fails (CI=true).
#define R3_REQUIRE_GOLDEN(var, rel)                                                          \
  std::string var = ::r3::test::golden_path(rel);                                            \
  if (var.empty()) {                                                                         \
    if (::r3::test::in_ci()) {                                                               \
      FAIL() << "golden data missing under CI: " << ::r3::test::golden_dir() << "/" << (rel); \
    } else {                                                                                 \
      GTEST_SKIP() << "golden data not found: " << ::r3::test::golden_dir() << "/" << (rel)  \
                   << " (set REGIST3R_GOLDEN_DIR)";                                          \
    }                                                                                        \
  }
