#include "tests/support/golden.h"

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <sstream>

namespace r3::test {

std::string golden_dir() {
  const char* env = std::getenv("REGIST3R_GOLDEN_DIR");
  return env && *env ? env : REGIST3R_DEFAULT_GOLDEN_DIR;
}

bool in_ci() {
  const char* ci = std::getenv("CI");
  return ci && std::string(ci) == "true";
}

std::string golden_path(const std::string& rel) {
  std::filesystem::path p = std::filesystem::path(golden_dir()) / rel;
  return std::filesystem::exists(p) ? p.string() : std::string();
}

Comparison compare(std::span<const float> out, std::span<const float> exp) {
  Comparison c;
  c.count = exp.size();
  if (out.size() != exp.size()) {
    c.finite = false;
    c.rel = c.rel_centered = INFINITY;
    return c;
  }
  double mean = 0;
  for (float e : exp) mean += e;
  mean /= exp.empty() ? 1 : double(exp.size());
  double diff2 = 0, exp2 = 0, cen2 = 0;
  for (size_t i = 0; i < exp.size(); ++i) {
    if (!std::isfinite(out[i])) c.finite = false;
    double d = double(out[i]) - exp[i];
    diff2 += d * d;
    exp2 += double(exp[i]) * exp[i];
    cen2 += (exp[i] - mean) * (exp[i] - mean);
    c.max_abs = std::max(c.max_abs, std::abs(d));
  }
  c.rel = exp2 > 0 ? std::sqrt(diff2 / exp2) : std::sqrt(diff2);
  c.rel_centered = cen2 > 0 ? std::sqrt(diff2 / cen2) : std::sqrt(diff2);
  if (!c.finite) c.rel = c.rel_centered = INFINITY;
  return c;
}

std::string Comparison::str() const {
  std::ostringstream os;
  os << "rel=" << rel << " rel_centered=" << rel_centered << " max_abs=" << max_abs << " n=" << count
     << (finite ? "" : " NON-FINITE");
  return os.str();
}

}  // namespace r3::test
