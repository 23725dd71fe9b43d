// The Vulkan runtime: reflection, binding validation, barriers, timestamps,
// memory errors, device selection, pipeline cache.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "runtime/ops/linear.h"
#include "runtime/ops/op_util.h"
#include "runtime/ops/shader_contracts.h"
#include "runtime/runtime.h"
#include "tests/support/errors.h"
#include "tests/support/vulkan_env.h"

using namespace r3;
using r3::test::error_of;

namespace {

class RuntimeTest : public r3::test::VulkanTest {};

TEST_F(RuntimeTest, ReflectsGemmInterface) {
  auto iface = reflect_spirv(embedded_shader("gemm"), "gemm");
  ASSERT_EQ(iface.bindings.size(), 5u);
  for (uint32_t b = 0; b < 4; ++b) {
    EXPECT_EQ(iface.bindings[b].kind, BindingKind::UniformTexelBuffer) << b;
    EXPECT_FALSE(iface.bindings[b].writable) << b;
  }
  EXPECT_EQ(iface.bindings[4].kind, BindingKind::StorageBuffer);
  EXPECT_TRUE(iface.bindings[4].writable);
  EXPECT_EQ(iface.push_constant_bytes, 16u);
  EXPECT_EQ(iface.spec_ids, (std::set<uint32_t>{0, 1, 2, 3, 4, 5, 6}));
  EXPECT_THROW(reflect_spirv(std::vector<uint32_t>{1, 2, 3}, "junk"), Error);
}

// Every shader's C++ push-constant struct and specialization-id enum
// (runtime/ops/*_shader.h) agree with its reflected interface, and every
// embedded shader has them.
TEST(ShaderContracts, EveryShaderMatchesItsHostMirror) {
  std::set<std::string> covered;
  for (const auto& c : ops::shader_contracts()) {
    EXPECT_EQ(ops::check_shader_contract(c), "") << c.shader;
    EXPECT_TRUE(covered.insert(c.shader).second) << c.shader << " listed twice";
  }
  for (const auto& name : embedded_shader_names()) EXPECT_TRUE(covered.count(name)) << name << " has no host contract";
  // A mismatch names the shader, the struct and both sizes, and the id sets.
  auto bad = ops::shader_contracts().front();
  const uint32_t reflected = bad.push_bytes;
  bad.push_bytes += 4;
  bad.spec_ids.insert(99);
  const std::string why = ops::check_shader_contract(bad);
  for (const std::string& part : {bad.shader, bad.push_struct, std::to_string(reflected), std::to_string(bad.push_bytes),
                                  std::string("99")})
    EXPECT_NE(why.find(part), std::string::npos) << part << " missing in: " << why;
  EXPECT_NE(ops::check_shader_contract({"no_such_shader", "X", 4, {}}), "");
}

// The argument checks the ops share (runtime/ops/op_util.h).
TEST_F(RuntimeTest, OpArgumentChecks) {
  auto whole = DeviceTensor::create(ctx(), {64}, DType::F32, "whole");
  const auto a = whole.view(0, {16}), a_again = whole.view(0, {16}), shifted = whole.view(8, {16}),
             head = whole.view(0, {8}), apart = whole.view(16, {16});
  auto other = DeviceTensor::create(ctx(), {16}, DType::F32, "other");
  EXPECT_TRUE(ops::overlaps(a, a_again));
  EXPECT_FALSE(ops::partially_overlaps(a, a_again));  // in place
  EXPECT_TRUE(ops::partially_overlaps(a, shifted));
  EXPECT_TRUE(ops::partially_overlaps(a, head));      // same start, shorter
  EXPECT_FALSE(ops::overlaps(a, apart));              // adjacent ranges share no byte
  EXPECT_FALSE(ops::overlaps(a, other));
  EXPECT_NO_THROW(ops::require_no_partial_overlap("op", a, {&a_again, &apart, nullptr}));
  EXPECT_NE(error_of([&] { ops::require_no_partial_overlap("op", a, {&apart, &shifted}); }).find("op: output partially"),
            std::string::npos);
  EXPECT_NE(error_of([&] { ops::require_no_overlap("op", a, {&a_again}); }).find("op: output overlaps"), std::string::npos);

  EXPECT_NO_THROW(ops::require_int32_indexing("op", {0, ops::kMaxInt32Index}));
  EXPECT_NE(error_of([] { ops::require_int32_indexing("op", {1, int64_t(1) << 31}, "tile count"); })
                .find("op: tile count too large for 32-bit indexing"),
            std::string::npos);

  auto half = DeviceTensor::create(ctx(), {4}, DType::F16, "half");
  EXPECT_NO_THROW(ops::require_float32("op", {&a, nullptr}));
  const std::string msg = error_of([&] { ops::require_float32("op", {&a, &half}); });
  EXPECT_NE(msg.find("op: float32 tensors only"), std::string::npos) << msg;
  EXPECT_NE(msg.find("F16 [4]"), std::string::npos) << msg;
}

TEST_F(RuntimeTest, RejectsBadDispatches) {

  const Kernel& k = ctx().kernels().get("gemm", SpecConstants().set(0, 64));
  auto t = r3::test::upload({16}, std::vector<float>(16, 1.f));
  CommandStream cs(ctx());
  int32_t push[4] = {1, 1, 1, 1};
  EXPECT_NE(error_of([&] { cs.dispatch(k, {bind(t)}, push, 16, {1, 1, 1}); }).find("declares 5 bindings"),
            std::string::npos);
  auto b = bind(t, VK_FORMAT_R32_SFLOAT);
  EXPECT_NE(error_of([&] { cs.dispatch(k, {b, b, b, b, bind(t)}, push, 8, {1, 1, 1}); }).find("push constants"),
            std::string::npos);
  EXPECT_NE(error_of([&] { cs.dispatch(k, {b, b, b, b, bind(t)}, push, 16, {0, 1, 1}); }).find("workgroup count"),
            std::string::npos);
  Binding over = bind(t);
  over.range = t.buffer->size() + 4;
  EXPECT_NE(error_of([&] { cs.dispatch(k, {b, b, b, b, over}, push, 16, {1, 1, 1}); }).find("outside buffer"),
            std::string::npos);
  EXPECT_NE(error_of([&] { ctx().kernels().get("gemm", SpecConstants().set(42, 1)); }).find("id 42"),
            std::string::npos);
  EXPECT_NE(error_of([&] { ctx().kernels().get("no_such_shader"); }).find("no_such_shader"), std::string::npos);
  EXPECT_EQ(cs.pending(), 0u);
}

TEST_F(RuntimeTest, StorageBindingLimitIsEnforced) {
  const auto limit = ctx().info().max_storage_buffer_range;
  if (limit >= (VkDeviceSize(1) << 30)) GTEST_SKIP() << "device storage range too large to exceed cheaply";
  auto big = DeviceTensor::create(ctx(), {int64_t(limit / 4 + 4)}, DType::F32, "big");
  auto x = r3::test::upload({1, 4}, {1, 2, 3, 4});
  auto w = r3::test::upload({1, 4}, {1, 2, 3, 4});
  CommandStream cs(ctx());
  auto msg = error_of([&] { ops::record_linear(cs, x, w, big.view(0, {1, 1})); });
  EXPECT_EQ(msg, "");  // a small view of a big buffer is fine
  cs.submit_and_wait();
  const Kernel& k = ctx().kernels().get("gemm", SpecConstants().set(0, 64));
  int32_t push[4] = {1, 1, 4, 1};
  auto b = bind(x, VK_FORMAT_R32_SFLOAT);
  msg = error_of([&] { cs.dispatch(k, {b, b, b, b, bind(big)}, push, 16, {1, 1, 1}); });
  EXPECT_NE(msg.find("storage binding limit"), std::string::npos) << msg;
}

TEST_F(RuntimeTest, BarriersOnlyWhereBuffersOverlap) {
  auto x = r3::test::upload({8, 16}, r3::test::random_floats(128, 1));
  auto w = r3::test::upload({16, 16}, r3::test::random_floats(256, 2));
  auto y1 = r3::test::poisoned({8, 16}), y2 = r3::test::poisoned({8, 16}), y3 = r3::test::poisoned({8, 16});
  CommandStream cs(ctx());
  ops::record_linear(cs, x, w, y1);
  ops::record_linear(cs, x, w, y2);  // independent: reads x, w; writes y2
  cs.submit_and_wait();
  EXPECT_EQ(cs.last_barrier_count(), 0u);
  ops::record_linear(cs, x, w, y1);
  ops::record_linear(cs, y1, w, y2);  // reads y1 written just before
  ops::record_linear(cs, x, w, y3);   // independent of both: no new barrier needed...
  ops::record_linear(cs, x, w, y1);   // ...but this overwrites y1, read by the second: barrier
  cs.submit_and_wait();
  EXPECT_EQ(cs.last_barrier_count(), 2u);
  // Two views of one buffer that do not overlap need no barrier.
  auto whole = r3::test::poisoned({16, 16});
  ops::record_linear(cs, x, w, whole.view(0, {8, 16}));
  ops::record_linear(cs, x, w, whole.view(128, {8, 16}));
  cs.submit_and_wait();
  EXPECT_EQ(cs.last_barrier_count(), 0u);
  auto a = whole.download(), b = y3.download();
  for (size_t i = 0; i < 128; ++i) {
    EXPECT_EQ(a[i], b[i]);
    EXPECT_EQ(a[128 + i], b[i]);
  }
}

TEST_F(RuntimeTest, ChainedDispatchesSeeEachOthersResults) {
  // y2 = (x W^T) W^T computed in one batch must equal two separate batches.
  auto x = r3::test::upload({17, 16}, r3::test::random_floats(17 * 16, 3));
  auto w = r3::test::upload({16, 16}, r3::test::random_floats(256, 4));
  auto y1 = r3::test::poisoned({17, 16}), y2 = r3::test::poisoned({17, 16});
  CommandStream cs(ctx());
  ops::record_linear(cs, x, w, y1);
  ops::record_linear(cs, y1, w, y2);
  cs.submit_and_wait();
  auto fused = y2.download();
  y1.poison();
  y2.poison();
  ops::record_linear(cs, x, w, y1);
  cs.submit_and_wait();
  ops::record_linear(cs, y1, w, y2);
  cs.submit_and_wait();
  EXPECT_EQ(fused, y2.download());
}

// Per-dispatch times measure the dispatch they are labelled with: a GEMM with
// 64x the rows of another (1792x512x512, ~15 ms on lavapipe, against a few
// hundred microseconds) takes clearly longer, and the times of one submit add up to no
// more than its wall time (a wrong timestamp period or order would break either).
TEST_F(RuntimeTest, TimestampsPerDispatch) {
  if (!ctx().info().timestamps) GTEST_SKIP() << "device has no timestamps";
  const int64_t K = 512, N = 512;
  // 28 and 64 x 28 rows: one register tile (28 rows on CPU devices), one pipeline to compile.
  auto x_small = r3::test::upload({28, K}, r3::test::random_floats(size_t(28 * K), 1));
  auto x_big = r3::test::upload({1792, K}, r3::test::random_floats(size_t(1792 * K), 3));
  auto w = r3::test::upload({N, K}, r3::test::random_floats(size_t(N * K), 2));
  auto y_small = r3::test::poisoned({28, N}), y_big = r3::test::poisoned({1792, N}), y_copy = r3::test::poisoned({28, N});
  CommandStream cs(ctx(), /*profile=*/true);
  auto record = [&] {
    ops::record_linear(cs, x_small, w, y_small);
    ops::record_linear(cs, x_big, w, y_big);
    cs.copy(y_small, y_copy);
  };
  record();  // first run: llvmpipe compiles each kernel at its first dispatch
  cs.submit_and_wait();
  record();
  cs.submit_and_wait();
  const auto& t = cs.timings();
  ASSERT_EQ(t.size(), 3u);
  EXPECT_NE(t[0].label.find("linear"), std::string::npos);
  EXPECT_NE(t[1].label.find("linear"), std::string::npos);
  EXPECT_EQ(t[2].label, "copy");
  double sum = 0;
  for (const auto& d : t) {
    EXPECT_TRUE(std::isfinite(d.ms) && d.ms >= 0) << d.label << ": " << d.ms << " ms";
    sum += d.ms;
  }
  EXPECT_GT(t[1].ms, 4 * t[0].ms) << "1792-row GEMM " << t[1].ms << " ms, 28-row GEMM " << t[0].ms << " ms";
  EXPECT_LE(sum, cs.last_submit_ms() * 1.01 + 0.01) << "dispatch times exceed the submit's wall time";
  EXPECT_DOUBLE_EQ(cs.last_submit_gpu_ms(), sum);
  EXPECT_EQ(y_copy.download(), y_small.download());
}

TEST_F(RuntimeTest, OutOfMemoryIsAnError) {
  auto msg = error_of([&] { Buffer::create(ctx(), ctx().heap_budget() + (VkDeviceSize(1) << 20), "huge weights"); });
  EXPECT_NE(msg.find("out of device memory"), std::string::npos) << msg;
  EXPECT_NE(msg.find("huge weights"), std::string::npos) << msg;
  // The context still works afterwards.
  auto t = r3::test::upload({4}, {1, 2, 3, 4});
  EXPECT_EQ(t.download(), (std::vector<float>{1, 2, 3, 4}));
}

TEST_F(RuntimeTest, MemoryAccounting) {
  auto before = ctx().allocated_bytes();
  {
    auto t = DeviceTensor::create(ctx(), {1 << 20}, DType::F32, "accounted");
    EXPECT_GE(ctx().allocated_bytes(), before + (4u << 20));
    EXPECT_GE(ctx().peak_allocated_bytes(), ctx().allocated_bytes());
  }
  EXPECT_EQ(ctx().allocated_bytes(), before);
}

TEST_F(RuntimeTest, TensorUploadDownloadAndViews) {
  auto t = r3::test::upload({2, 3}, {1, 2, 3, 4, 5, 6});
  EXPECT_EQ(t.view(3, {3}).download(), (std::vector<float>{4, 5, 6}));
  EXPECT_THROW(t.view(7, {3}), Error);  // past the (16-byte rounded) buffer
  EXPECT_THROW(t.upload(std::vector<float>{1, 2}), Error);
  auto h = DeviceTensor::create(ctx(), {3}, DType::F16, "half");
  h.upload(std::vector<float>{1.5f, -2.f, 0.25f});
  EXPECT_EQ(h.download(), (std::vector<float>{1.5f, -2.f, 0.25f}));
}

TEST(DeviceSelection, ByIndexNameAndErrors) {
  auto devices = Context::list_devices();
  ASSERT_FALSE(devices.empty());
  EXPECT_NE(error_of([] { ContextOptions o; o.device = "no-such-device-xyz"; Context c(o); }).find("no-such-device-xyz"),
            std::string::npos);
  EXPECT_NE(error_of([] { ContextOptions o; o.device = "99"; Context c(o); }).find("out of range"), std::string::npos);
  ContextOptions o;
  o.device = devices[0].name.substr(0, 4);
  o.pipeline_cache_path = "off";
  Context c(o);
  EXPECT_EQ(c.info().name, devices[0].name);
  EXPECT_NE(devices[0].summary().find("subgroup size"), std::string::npos);
}

TEST(PipelineCache, WrittenAndReused) {
  auto dir = std::filesystem::temp_directory_path() / ("r3_pcache_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  ContextOptions o;
  o.pipeline_cache_path = (dir / "cache.bin").string();
  {
    Context c(o);
    EXPECT_EQ(c.pipeline_cache_loaded_bytes(), 0u);  // no file yet
    c.kernels().get("gemm", SpecConstants().set(0, 64));
  }
  ASSERT_TRUE(std::filesystem::exists(dir / "cache.bin"));
  const auto written = std::filesystem::file_size(dir / "cache.bin");
  EXPECT_GE(written, 32u);  // at least the header (lavapipe stores no pipelines)
  // The next context hands the whole file to the driver.
  {
    Context c(o);
    EXPECT_EQ(c.pipeline_cache_loaded_bytes(), written);
  }
  // A corrupt cache file is ignored, not fatal.
  { std::ofstream(dir / "cache.bin", std::ios::trunc) << "garbage"; }
  {
    Context c(o);
    EXPECT_EQ(c.pipeline_cache_loaded_bytes(), 0u);
    EXPECT_NO_THROW(c.kernels().get("gemm", SpecConstants().set(0, 64)));
  }
  std::filesystem::remove_all(dir);
}

// REGIST3R_VALIDATION=fatal (ContextOptions::validation_fatal), which the
// command-line tests run under: a message, here one submitted through
// VK_EXT_debug_utils as the validation layer would send it, ends the process
// with the message and kValidationExitCode.
TEST(ValidationFatal, AnyMessageEndsTheProcessWithTheMessage) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(
      {
        ContextOptions o;
        o.validation_fatal = true;
        o.pipeline_cache_path = "off";
        o.tuning_path = "off";
        Context ctx(o);
        auto submit = reinterpret_cast<PFN_vkSubmitDebugUtilsMessageEXT>(
            vkGetInstanceProcAddr(ctx.instance(), "vkSubmitDebugUtilsMessageEXT"));
        if (!ctx.validation_enabled() || !submit) std::_Exit(1);
        VkDebugUtilsMessengerCallbackDataEXT data{VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CALLBACK_DATA_EXT};
        data.pMessage = "a message submitted by the test";
        submit(ctx.instance(), VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT,
               VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT, &data);
        std::_Exit(0);  // not reached when the message ends the process
      },
      ::testing::ExitedWithCode(kValidationExitCode), "a message submitted by the test");
}

}  // namespace
