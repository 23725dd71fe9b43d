#include "tests/support/vulkan_env.h"

#include <cstdlib>
#include <memory>
#include <string>

#include "tests/support/golden.h"

namespace r3::test {
namespace {

std::unique_ptr<Context>& context_slot() {
  static std::unique_ptr<Context> ctx;
  return ctx;
}

bool validation_wanted() {
  const char* v = std::getenv("REGIST3R_TEST_VALIDATION");
  if (in_ci()) return true;
  return !(v && std::string(v) == "0");
}

class ValidationEnvironment : public ::testing::Environment {
 public:
  void TearDown() override {
    auto& ctx = context_slot();
    if (!ctx) return;
    EXPECT_EQ(ctx->validation_message_count(), 0u) << "Vulkan validation reported messages during the run";
    ctx.reset();
  }
};

const bool registered = [] {
  ::testing::AddGlobalTestEnvironment(new ValidationEnvironment);
  return true;
}();

}  // namespace

Context& context() {
  auto& ctx = context_slot();
  if (!ctx) {
    ContextOptions opt;
    opt.validation = validation_wanted();
    // Built-in kernel configurations, whatever a developer's machine has tuned;
    // the tuning tests fill this in-memory table themselves.
    opt.tuning_path = "off";
    ctx = std::make_unique<Context>(opt);
    if (opt.validation && !ctx->validation_enabled())
      throw Error("validation layer loaded without VK_EXT_debug_utils: messages cannot be counted");
  }
  return *ctx;
}

void VulkanTest::SetUp() { messages_before_ = context().validation_message_count(); }

void VulkanTest::TearDown() {
  auto msgs = context().validation_messages();
  for (size_t i = messages_before_; i < msgs.size(); ++i) ADD_FAILURE() << "Vulkan validation: " << msgs[i];
}

std::vector<float> random_floats(size_t n, uint32_t seed, float lo, float hi) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> d(lo, hi);
  std::vector<float> v(n);
  for (auto& x : v) x = d(rng);
  return v;
}

DeviceTensor upload(const std::vector<int64_t>& shape, const std::vector<float>& values, const char* label) {
  return DeviceTensor::from_floats(context(), shape, values, label);
}

DeviceTensor poisoned(const std::vector<int64_t>& shape, const char* label) {
  auto t = DeviceTensor::create(context(), shape, DType::F32, label);
  t.poison();
  return t;
}

DeviceTensor upload_f16(const std::vector<int64_t>& shape, std::vector<float>& values) {
  std::vector<uint16_t> h(values.size());
  for (size_t i = 0; i < values.size(); ++i) {
    h[i] = float_to_half(values[i]);
    values[i] = half_to_float(h[i]);
  }
  DeviceTensor t = DeviceTensor::create(context(), shape, DType::F16, "f16 param");
  t.upload_bytes(h.data(), h.size() * 2);
  return t;
}

}  // namespace r3::test
