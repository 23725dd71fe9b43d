// Umeyama similarity alignment and the Regist3R pointmap normalisation.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/Eigenvalues>

#include "core/error.h"
#include "model/architecture/pointmap_normalization.h"
#include "model/checkpoint/safetensors.h"
#include "pipeline/geometry/similarity_alignment.h"
#include "tests/support/golden.h"

namespace r3 {
namespace {

Eigen::Matrix3d random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized().toRotationMatrix();
}

std::vector<Eigen::Vector3d> random_points(std::mt19937& rng, size_t n, double spread = 1.0) {
  std::normal_distribution<double> d(0, spread);
  std::vector<Eigen::Vector3d> p(n);
  for (auto& x : p) x = Eigen::Vector3d(d(rng), 0.5 * d(rng), 2.0 * d(rng)) + Eigen::Vector3d(1, -2, 3);
  return p;
}

double objective(const Similarity3d& sim, const std::vector<Eigen::Vector3d>& x, const std::vector<Eigen::Vector3d>& y,
                 const std::vector<double>& w) {
  double f = 0;
  for (size_t i = 0; i < x.size(); ++i) f += w[i] * (sim * x[i] - y[i]).squaredNorm();
  return f;
}

TEST(Umeyama, RecoversPlantedSimilarity) {
  std::mt19937 rng(1);
  const auto src = random_points(rng, 200);
  Similarity3d truth;
  truth.scale = 2.7;
  truth.rotation = random_rotation(rng);
  truth.translation = Eigen::Vector3d(0.3, -4.0, 11.0);
  std::vector<Eigen::Vector3d> dst;
  for (const auto& x : src) dst.push_back(truth.scale * truth.rotation * x + truth.translation);
  const Similarity3d est = umeyama(src, dst);
  EXPECT_NEAR(est.scale, truth.scale, 1e-10);
  EXPECT_LT((est.rotation - truth.rotation).norm(), 1e-10);
  EXPECT_LT((est.translation - truth.translation).norm(), 1e-9);
  EXPECT_NEAR(est.rotation.determinant(), 1.0, 1e-12);
  // Rigid variant keeps s = 1 and still finds R when the data are rigid.
  std::vector<Eigen::Vector3d> dst_rigid;
  for (const auto& x : src) dst_rigid.push_back(truth.rotation * x + truth.translation);
  const Similarity3d rigid = umeyama(src, dst_rigid, {.estimate_scale = false});
  EXPECT_EQ(rigid.scale, 1.0);
  EXPECT_LT((rigid.rotation - truth.rotation).norm(), 1e-10);
}

TEST(Umeyama, ZeroWeightsIgnoreOutliers) {
  std::mt19937 rng(2);
  const auto src = random_points(rng, 300);
  Similarity3d truth{0.4, random_rotation(rng), Eigen::Vector3d(1, 2, 3)};
  std::vector<Eigen::Vector3d> dst;
  std::vector<double> w;
  std::uniform_real_distribution<double> u(0.5, 3.0);
  for (size_t i = 0; i < src.size(); ++i) {
    const bool outlier = i % 3 == 0;
    dst.push_back(outlier ? Eigen::Vector3d(100.0 * u(rng), -50, 7) : truth * src[i]);
    w.push_back(outlier ? 0.0 : u(rng));
  }
  const Similarity3d est = umeyama_weighted(src, dst, w);
  EXPECT_NEAR(est.scale, truth.scale, 1e-10);
  EXPECT_LT((est.rotation - truth.rotation).norm(), 1e-10);
  EXPECT_LT((est.translation - truth.translation).norm(), 1e-10);
}

// Naive reference: an integer weight k is the same as k copies of the point.
TEST(Umeyama, IntegerWeightsEqualDuplicatedPoints) {
  std::mt19937 rng(3);
  const auto src = random_points(rng, 50);
  auto dst = random_points(rng, 50, 2.0);  // unrelated clouds: a genuine least-squares fit
  std::vector<double> w;
  std::vector<Eigen::Vector3d> src_dup, dst_dup;
  for (size_t i = 0; i < src.size(); ++i) {
    const int k = 1 + int(i % 4);
    w.push_back(k);
    for (int r = 0; r < k; ++r) {
      src_dup.push_back(src[i]);
      dst_dup.push_back(dst[i]);
    }
  }
  const Similarity3d a = umeyama_weighted(src, dst, w);
  const Similarity3d b = umeyama(src_dup, dst_dup);
  EXPECT_NEAR(a.scale, b.scale, 1e-12);
  EXPECT_LT((a.rotation - b.rotation).norm(), 1e-10);
  EXPECT_LT((a.translation - b.translation).norm(), 1e-10);
}

// The reflection case: dst is a mirrored copy of src, so the unconstrained
// optimum is a reflection and the proper-rotation optimum needs the corrected
// singular-value sum in the scale. Checks optimality directly (no formula reuse):
// (1) s equals the closed-form optimal scale for the returned R and t,
// (2) no small perturbation of s, R or t lowers the objective,
// (3) the official scale (plain sum of singular values) gives a higher objective.
TEST(Umeyama, ReflectionCaseIsOptimal) {
  std::mt19937 rng(4);
  const auto src = random_points(rng, 120);
  std::vector<Eigen::Vector3d> dst;
  std::vector<double> w;
  std::uniform_real_distribution<double> u(0.2, 2.0);
  const Eigen::Matrix3d mirror = Eigen::Vector3d(1, 1, -1).asDiagonal();
  const Eigen::Matrix3d Rt = random_rotation(rng);
  for (const auto& x : src) {
    dst.push_back(1.5 * Rt * mirror * x + Eigen::Vector3d(0.1, 0.2, 0.3));
    w.push_back(u(rng));
  }
  const Similarity3d est = umeyama_weighted(src, dst, w);
  EXPECT_NEAR(est.rotation.determinant(), 1.0, 1e-12);

  // (1) optimal s for fixed R: s* = sum w (y - my).R(x - mx) / sum w |x - mx|^2
  double W = 0;
  Eigen::Vector3d mx = Eigen::Vector3d::Zero(), my = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < src.size(); ++i) {
    W += w[i];
    mx += w[i] * src[i];
    my += w[i] * dst[i];
  }
  mx /= W;
  my /= W;
  double num = 0, den = 0;
  for (size_t i = 0; i < src.size(); ++i) {
    num += w[i] * (dst[i] - my).dot(est.rotation * (src[i] - mx));
    den += w[i] * (src[i] - mx).squaredNorm();
  }
  EXPECT_NEAR(est.scale, num / den, 1e-10);

  // (2) local optimality
  const double f0 = objective(est, src, dst, w);
  for (int axis = 0; axis < 3; ++axis) {
    for (double eps : {-1e-3, 1e-3}) {
      Similarity3d p = est;
      p.rotation = Eigen::AngleAxisd(eps, Eigen::Vector3d::Unit(axis)).toRotationMatrix() * est.rotation;
      EXPECT_GE(objective(p, src, dst, w), f0);
      p = est;
      p.translation[axis] += eps;
      EXPECT_GE(objective(p, src, dst, w), f0);
    }
  }
  for (double eps : {-1e-3, 1e-3}) {
    Similarity3d p = est;
    p.scale += eps;
    EXPECT_GE(objective(p, src, dst, w), f0);
  }

  // (3) the official scale: sum of the uncorrected singular values.
  Eigen::Matrix3d sigma = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < src.size(); ++i) sigma += w[i] * (dst[i] - my) * (src[i] - mx).transpose();
  // singular values = sqrt(eigenvalues of sigma^T sigma)
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(sigma.transpose() * sigma);
  const Eigen::Vector3d sv = eig.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  Similarity3d official = est;
  official.scale = sv.sum() / den;
  official.translation = my - official.scale * est.rotation * mx;
  EXPECT_GT(official.scale, est.scale * 1.01);
  EXPECT_GT(objective(official, src, dst, w), f0 * 1.0001);
}

TEST(Umeyama, FloatOverloadAndApply) {
  std::mt19937 rng(5);
  const auto src = random_points(rng, 100);
  Similarity3d truth{1.7, random_rotation(rng), Eigen::Vector3d(-1, 0.5, 2)};
  std::vector<float> xs, ys, ws;
  for (const auto& x : src) {
    const Eigen::Vector3d y = truth * x;
    for (int k = 0; k < 3; ++k) {
      xs.push_back(float(x[k]));
      ys.push_back(float(y[k]));
    }
    ws.push_back(1.0f);
  }
  const Similarity3d est = umeyama_weighted(xs, ys, ws);
  EXPECT_NEAR(est.scale, truth.scale, 1e-5);
  EXPECT_LT((est.rotation - truth.rotation).norm(), 1e-5);
  const Similarity3d est_unweighted = umeyama_weighted(xs, ys, std::span<const float>{});
  EXPECT_NEAR(est_unweighted.scale, est.scale, 1e-12);

  // apply_similarity is s R x + t (not the official einsum's R^T x).
  std::vector<float> moved = xs;
  apply_similarity(est, moved);
  double err = 0, err_transposed = 0;
  for (size_t i = 0; i < src.size(); ++i) {
    const Eigen::Vector3d m(moved[i * 3], moved[i * 3 + 1], moved[i * 3 + 2]);
    const Eigen::Vector3d y(ys[i * 3], ys[i * 3 + 1], ys[i * 3 + 2]);
    err = std::max(err, (m - y).norm());
    const Eigen::Vector3d transposed = est.scale * est.rotation.transpose() * src[i] + est.translation;
    err_transposed = std::max(err_transposed, (transposed - y).norm());
  }
  EXPECT_LT(err, 1e-4);
  EXPECT_GT(err_transposed, 0.1);  // the official convention would misplace the points

  const Similarity3d inv = est.inverse();
  const Eigen::Vector3d x(0.3, 0.2, -0.1);
  EXPECT_LT((inv * (est * x) - x).norm(), 1e-12);
  EXPECT_LT(((est.matrix() * x.homogeneous()).head<3>() - est * x).norm(), 1e-12);
}

TEST(Umeyama, BadInputThrows) {
  std::vector<Eigen::Vector3d> a(5, Eigen::Vector3d(1, 2, 3)), b(5, Eigen::Vector3d(0, 0, 0)), c(4);
  EXPECT_THROW(umeyama(a, b), Error);  // identical source points
  EXPECT_THROW(umeyama(a, c), Error);  // sizes differ
  std::mt19937 rng(6);
  auto p = random_points(rng, 5);
  std::vector<double> zero(5, 0.0), neg{1, 1, -1, 1, 1};
  EXPECT_THROW(umeyama_weighted(p, p, zero), Error);
  EXPECT_THROW(umeyama_weighted(p, p, neg), Error);
  p[2].x() = NAN;
  EXPECT_THROW(umeyama(p, p), Error);
  EXPECT_THROW(umeyama(std::span<const Eigen::Vector3d>{}, std::span<const Eigen::Vector3d>{}), Error);
}

// ---------------- pointmap normalisation ----------------

std::vector<float> random_pointmap(std::mt19937& rng, size_t npix, double scale, Eigen::Vector3d offset) {
  std::normal_distribution<double> d(0, scale);
  std::vector<float> p(npix * 3);
  for (size_t i = 0; i < npix; ++i)
    for (int k = 0; k < 3; ++k) p[i * 3 + k] = float(offset[k] + d(rng) * (k + 1));
  return p;
}

TEST(PointmapNormalization, MatchesNaiveReference) {
  std::mt19937 rng(7);
  auto P = random_pointmap(rng, 48 * 64, 2.0, {3, -1, 10});
  P[5 * 3] = 1000.f;  // a far outlier: inference normalisation has no mask, so it must count
  // naive double reference
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  const size_t n = P.size() / 3;
  for (size_t i = 0; i < n; ++i) m += Eigen::Vector3d(P[i * 3], P[i * 3 + 1], P[i * 3 + 2]);
  m /= double(n);
  double s = 0;
  for (size_t i = 0; i < n; ++i) s += (Eigen::Vector3d(P[i * 3], P[i * 3 + 1], P[i * 3 + 2]) - m).norm();
  s /= double(n);

  const PointmapNormalization norm = compute_pointmap_normalization(P);
  EXPECT_LT((norm.mean.cast<double>() - m).norm(), 1e-5 * m.norm());
  EXPECT_NEAR(norm.scale, s, 1e-5 * s);

  std::vector<float> Pn(P.size());
  normalize_pointmap(P, norm, Pn);
  for (size_t i = 0; i < P.size(); ++i)
    ASSERT_NEAR(Pn[i], (P[i] - m[int(i % 3)]) / (s + 1e-8), 1e-4) << i;
  // Properties: centred, unit mean distance.
  Eigen::Vector3d mn = Eigen::Vector3d::Zero();
  double sn = 0;
  for (size_t i = 0; i < n; ++i) mn += Eigen::Vector3d(Pn[i * 3], Pn[i * 3 + 1], Pn[i * 3 + 2]);
  mn /= double(n);
  for (size_t i = 0; i < n; ++i) sn += Eigen::Vector3d(Pn[i * 3], Pn[i * 3 + 1], Pn[i * 3 + 2]).norm();
  EXPECT_LT(mn.norm(), 1e-5);
  EXPECT_NEAR(sn / double(n), 1.0, 1e-5);

  // De-normalisation inverts it (up to the 1e-8 in the denominator).
  std::vector<float> back(P.size());
  denormalize_pointmap(Pn, norm, back);
  for (size_t i = 0; i < P.size(); ++i) ASSERT_NEAR(back[i], P[i], 1e-5 * (std::abs(P[i]) + s)) << i;
}

// The float32 summation order of PyTorch's CPU sum over a strided row, written
// out by hand for n = 4 * 49 + 3: four lanes (element i feeds lane i % 4); each
// lane sums runs of 16 of its elements from zero and chains the runs
// ((S0 + S1) + S2), its last partial run (one element) is added to that chain;
// the 3 tail elements join lane 0, then lanes 1, 2, 3 are added in turn.
TEST(PointmapNormalization, StridedSumFollowsTheReferenceOrder) {
  const size_t n = 4 * 49 + 3, stride = 3;
  int order_sensitive = 0;
  for (uint32_t seed = 0; seed < 20; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-1.f, 1.f);
    std::vector<float> xyz(n * stride);
    for (size_t i = 0; i < xyz.size(); ++i) xyz[i] = u(rng) * (i % 7 == 0 ? 3e4f : 1.f);
    const float* x = xyz.data() + 1;  // the y channel
    auto at = [&](size_t i) { return x[i * stride]; };
    float lane[4];
    for (size_t l = 0; l < 4; ++l) {
      float chain = 0;
      for (size_t run = 0; run < 3; ++run) {
        float s = 0;
        for (size_t r = run * 16; r < run * 16 + 16; ++r) s += at(r * 4 + l);
        chain += s;
      }
      lane[l] = at(48 * 4 + l) + chain;
    }
    float want = lane[0];
    for (size_t i = 49 * 4; i < n; ++i) want += at(i);
    for (size_t l = 1; l < 4; ++l) want += lane[l];
    const float got = strided_sum_float32(x, stride, n);
    EXPECT_EQ(got, want) << "seed " << seed;
    float running = 0;
    double exact = 0;
    for (size_t i = 0; i < n; ++i) running += at(i), exact += at(i);
    order_sensitive += running != want;
    EXPECT_NEAR(got, exact, 1e-5 * 3e4);
    // The normalisation mean is this sum over the pixel count.
    EXPECT_EQ(compute_pointmap_normalization(xyz).mean.y(), got / float(n)) << "seed " << seed;
  }
  // The data are order sensitive: a plain running sum mostly rounds differently.
  EXPECT_GE(order_sensitive, 10);
}

TEST(PointmapNormalization, BatchedIsPerSample) {
  std::mt19937 rng(8);
  const size_t npix = 200;
  auto a = random_pointmap(rng, npix, 0.5, {0, 0, 1});
  auto b = random_pointmap(rng, npix, 7.0, {-20, 5, 40});
  std::vector<float> ab(a);
  ab.insert(ab.end(), b.begin(), b.end());
  std::vector<float> out(ab.size());
  const auto norms = normalize_pointmaps(ab, 2, out);
  ASSERT_EQ(norms.size(), 2u);
  const auto na = compute_pointmap_normalization(a), nb = compute_pointmap_normalization(b);
  EXPECT_EQ(norms[0].mean, na.mean);
  EXPECT_EQ(norms[0].scale, na.scale);
  EXPECT_EQ(norms[1].mean, nb.mean);
  EXPECT_EQ(norms[1].scale, nb.scale);
  EXPECT_GT(norms[1].scale, 5 * norms[0].scale);
  std::vector<float> back(ab.size());
  denormalize_pointmaps(out, norms, back);
  for (size_t i = 0; i < ab.size(); ++i) ASSERT_NEAR(back[i], ab[i], 1e-4 * (std::abs(ab[i]) + 1)) << i;
  EXPECT_THROW(normalize_pointmaps(ab, 7, out), Error);
}

TEST(PointmapNormalization, ConfidenceFeedbackAndErrors) {
  std::vector<float> c{1.0f, 3.0f, 9.0f, 1e6f};
  const auto f = confidence_feedback(c);
  for (size_t i = 0; i < c.size(); ++i) EXPECT_FLOAT_EQ(f[i], c[i] / (1 + c[i]));
  EXPECT_FLOAT_EQ(f[0], 0.5f);
  EXPECT_FLOAT_EQ(f[1], 0.75f);
  std::vector<float> bad{1, 2, NAN, 4, 5, 6};
  EXPECT_THROW(compute_pointmap_normalization(bad), Error);
  EXPECT_THROW(compute_pointmap_normalization(std::vector<float>{1, 2}), Error);
  EXPECT_THROW(compute_pointmap_normalization(std::vector<float>{}), Error);
}

// One DUSt3R-dagger step computed correctly (golden dust3r_dagger, from the
// official DUSt3R outputs, the similarity in float64): our step fits s, R, t
// to 1e-6 and puts the child in world coordinates to 1e-4. The official
// infer_then_align applies R transposed; the golden rotation is far from
// symmetric, so that mistake cannot pass here.
TEST(DaggerGolden, MatchesTheCorrectInferThenAlignStep) {
  R3_REQUIRE_GOLDEN(dir, "dust3r_dagger");
  auto g = SafetensorsFile::open(dir + "/expected.safetensors");
  const auto parent_pair = g.at("dust3r_pts3d_1").to_float(), parent_conf = g.at("dust3r_conf_1").to_float();
  const auto parent_world = g.at("parent_world_pts3d").to_float();
  auto child = g.at("dust3r_pts3d_2").to_float();
  const Similarity3d sim = align_pair_to_world(parent_pair, parent_conf, parent_world, child);

  const auto s = g.at("similarity_s").view<double>();
  const auto R = g.at("similarity_R").view<double>();
  const auto t = g.at("similarity_t").view<double>();
  Eigen::Matrix3d R_gt;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R_gt(r, c) = R[size_t(3 * r + c)];
  const Eigen::Vector3d t_gt(t[0], t[1], t[2]);
  ASSERT_GT((R_gt - R_gt.transpose()).cwiseAbs().maxCoeff(), 1e-3) << "the case cannot tell R from R^T";
  EXPECT_NEAR(sim.scale, s[0], 1e-6 * std::abs(s[0]));
  EXPECT_LE((sim.rotation - R_gt).cwiseAbs().maxCoeff(), 1e-6) << sim.rotation << "\nvs\n" << R_gt;
  EXPECT_LE((sim.translation - t_gt).norm(), 1e-6 * std::max(1.0, t_gt.norm())) << sim.translation.transpose();

  const auto expected = g.at("child_world_pts3d").to_float();
  const auto cmp = r3::test::compare(child, expected);
  EXPECT_TRUE(cmp.within(1e-4)) << cmp.str();
}

}  // namespace
}  // namespace r3
