// The reuse paths the pipeline depends on give the plain call's numbers:
// features encoded once, a reference side computed once for many targets,
// several targets in one batch.
#include <gtest/gtest.h>

#include "model/golden_io.h"
#include "model/network_from_checkpoint.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

using namespace r3;

namespace {

HostTensor sample(const HostTensor& t, int64_t b) {
  auto v = t.to_float();
  const int64_t per = t.numel() / t.shape[0];
  std::vector<int64_t> shape = t.shape;
  shape[0] = 1;
  return HostTensor::from_floats(shape, std::vector<float>(v.begin() + b * per, v.begin() + (b + 1) * per));
}

void expect_close(const HostTensor& a, const HostTensor& b, const std::string& what, double tol = 1e-6) {
  ASSERT_EQ(a.shape, b.shape) << what;
  auto cmp = r3::test::compare(a.to_float(), b.to_float());
  EXPECT_TRUE(cmp.within(tol)) << what << ": " << cmp.str();
}

class NetworkReuse : public r3::test::VulkanTest {};

TEST_F(NetworkReuse, Regist3RReferenceSideAndBatches) {
  R3_REQUIRE_GOLDEN(dir, "regist3r_tiny_portrait_b2");
  auto model = load_model(dir + "/model.pth");
  auto in = SafetensorsFile::open(dir + "/inputs.safetensors");
  Regist3RNetwork net(ctx(), model.config, model.lookup());
  auto batch = net.forward(in.at("img_ref"), in.at("pts_ref"), in.at("conf_ref"), in.at("img"));

  // Per sample through the reuse API equals the batched call.
  std::vector<ReferenceSide> sides;
  std::vector<DeviceTensor> targets;
  for (int64_t b = 0; b < 2; ++b) {
    sides.push_back(net.reference_side(sample(in.at("img_ref"), b), sample(in.at("pts_ref"), b),
                                       sample(in.at("conf_ref"), b)));
    auto img = sample(in.at("img"), b);
    targets.push_back(net.encode(net.upload_image(img, "img")));
    auto one = net.register_targets({&sides[size_t(b)]}, {targets[size_t(b)]});
    expect_close(one.at("pts3d"), sample(batch.at("pts3d"), b), "pts3d sample " + std::to_string(b));
    expect_close(one.at("conf"), sample(batch.at("conf"), b), "conf sample " + std::to_string(b));
  }
  // One reference side shared by two targets in one batch equals two plain calls.
  auto shared = net.register_targets({&sides[0], &sides[0]}, {targets[0], targets[1]});
  auto plain1 = net.forward(sample(in.at("img_ref"), 0), sample(in.at("pts_ref"), 0), sample(in.at("conf_ref"), 0),
                            sample(in.at("img"), 1));
  expect_close(sample(shared.at("pts3d"), 0), sample(batch.at("pts3d"), 0), "shared side, target 0");
  expect_close(sample(shared.at("pts3d"), 1), plain1.at("pts3d"), "shared side, target 1");
  expect_close(sample(shared.at("conf"), 1), plain1.at("conf"), "shared side, target 1 conf");
  // And the two targets really differ (the test would not notice a copy otherwise).
  auto d = r3::test::compare(sample(shared.at("pts3d"), 0).to_float(), sample(shared.at("pts3d"), 1).to_float());
  EXPECT_GT(d.rel, 1e-3);
}

TEST_F(NetworkReuse, Dust3rFromEncodedFeatures) {
  R3_REQUIRE_GOLDEN(dir, "dust3r_tiny");
  auto model = load_model(dir + "/model.pth");
  auto in = SafetensorsFile::open(dir + "/inputs.safetensors");
  Dust3rNetwork net(ctx(), model.config, model.lookup());
  auto plain = net.forward(in.at("img1"), in.at("img2"));
  auto e1 = net.encode(net.upload_image(in.at("img1"), "img1"));
  auto e2 = net.encode(net.upload_image(in.at("img2"), "img2"));
  const auto& s = in.at("img1").shape;
  auto reused = net.forward_encoded(e1, e2, net.grid(s[0], s[2], s[3]));
  for (auto& [name, t] : plain) expect_close(reused.at(name), t, name);
}

}  // namespace
