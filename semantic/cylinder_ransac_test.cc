#include "semantic/cylinder_ransac.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "semantic/cylinder.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

struct Scene {
  Cylinder truth;
  std::vector<Eigen::Vector3d> points, normals;
  int num_inliers = 0;
};

// A trunk seen from one side: `n_in` points on a 160 degree arc with
// Gaussian noise sigma along the normal, normals with ~3 degrees of noise,
// and `n_out` outliers uniform in a box around it (leaves, background).
Scene MakeScene(int n_in, int n_out, double sigma, unsigned seed) {
  std::mt19937 rng(seed);
  Scene s;
  s.truth.point = Eigen::Vector3d(0.02, -0.01, 0.8);
  s.truth.axis = Eigen::Vector3d(0.1, -1.0, 0.2).normalized();
  s.truth.radius = 0.035;
  Eigen::Vector3d e1, e2;
  OrthonormalBasis(s.truth.axis, &e1, &e2);
  std::uniform_real_distribution<double> phi(-80 * M_PI / 180, 80 * M_PI / 180);
  std::uniform_real_distribution<double> h(-0.1, 0.1);
  std::normal_distribution<double> g(0.0, 1.0);
  // Direction towards the camera (origin) in the cross-section.
  Eigen::Vector3d towards = -s.truth.point;
  towards -= towards.dot(s.truth.axis) * s.truth.axis;
  towards.normalize();
  const Eigen::Vector3d side = s.truth.axis.cross(towards);
  for (int i = 0; i < n_in; ++i) {
    const double a = phi(rng);
    const Eigen::Vector3d n = std::cos(a) * towards + std::sin(a) * side;
    s.points.push_back(s.truth.point + h(rng) * s.truth.axis +
                       (s.truth.radius + sigma * g(rng)) * n);
    s.normals.push_back(
        (n + 0.04 * Eigen::Vector3d(g(rng), g(rng), g(rng))).normalized());
  }
  std::uniform_real_distribution<double> u(-0.15, 0.15);
  for (int i = 0; i < n_out; ++i) {
    s.points.push_back(s.truth.point + Eigen::Vector3d(u(rng), u(rng), u(rng)));
    s.normals.push_back(Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized());
  }
  s.num_inliers = n_in;
  return s;
}

double AxisOffset(const Cylinder& truth, const Cylinder& est) {
  const Eigen::Vector3d d = truth.point - est.point;
  return (d - d.dot(est.axis) * est.axis).norm();
}

void ExpectRecovered(const Scene& s, const Cylinder& est, double radius_tol,
                     double axis_tol_deg, double offset_tol) {
  EXPECT_NEAR(est.radius, s.truth.radius, radius_tol);
  EXPECT_GT(std::abs(est.axis.dot(s.truth.axis)),
            std::cos(axis_tol_deg * M_PI / 180.0));
  EXPECT_LT(AxisOffset(s.truth, est), offset_tol);
}

class CylinderRansacOutliers
    : public ::testing::TestWithParam<std::tuple<CylinderSolver, double>> {};

// 30% and 50% outliers, sigma = 1 mm. Tolerances: the refined radius of
// ~500 points on a 160 degree arc has a standard error of a few 0.1 mm;
// the RANSAC model itself (before refinement) is allowed 3 sigma threshold
// slack.
TEST_P(CylinderRansacOutliers, RecoversRadiusAndAxis) {
  const auto [solver, outlier_fraction] = GetParam();
  const double sigma = 0.001;
  const int n_in = 500;
  const int n_out = static_cast<int>(
      std::round(n_in * outlier_fraction / (1 - outlier_fraction)));
  const Scene s = MakeScene(n_in, n_out, sigma, 5);
  CylinderRansacOptions opt;
  opt.solver = solver;
  opt.inlier_threshold_m = 3 * sigma;
  opt.max_iterations = 20000;
  const CylinderRansacResult r = RansacCylinder(s.points, s.normals, opt);
  ASSERT_TRUE(r.success);
  // The raw RANSAC model is off by up to about a sigma, so its 3 sigma band
  // holds most (not 99.7%) of the true inliers; a few outliers fall inside.
  EXPECT_GT(r.num_inliers, 0.6 * n_in);
  EXPECT_LT(r.num_inliers, 1.1 * n_in);
  ExpectRecovered(s, r.cylinder, 3 * sigma, 8.0, 4 * sigma);

  CylinderRefineOptions ro;
  ro.loss_scale_m = sigma;
  CylinderRefineReport report;
  const Cylinder refined = RefineCylinder(s.points, r.cylinder, ro, &report);
  EXPECT_TRUE(report.converged);
  ExpectRecovered(s, refined, 0.5 * sigma, 1.5, sigma);
  // The refined 3 sigma band holds 99.7% of the true inliers (and the few
  // uniform outliers that fall into the 6 mm shell).
  int in_band = 0;
  for (const auto& x : s.points) {
    in_band += std::abs(refined.SignedDistance(x)) < 3 * sigma ? 1 : 0;
  }
  EXPECT_GT(in_band, 0.97 * n_in);
  EXPECT_LT(in_band, 1.1 * n_in);
}

INSTANTIATE_TEST_SUITE_P(
    Solvers, CylinderRansacOutliers,
    ::testing::Combine(::testing::Values(CylinderSolver::kTwoOrientedPoints,
                                         CylinderSolver::kNinePoints),
                       ::testing::Values(0.3, 0.5)));

TEST(CylinderRansacTest, RadiusLimitsRejectTheTrueCylinder) {
  const Scene s = MakeScene(300, 0, 0.001, 6);
  CylinderRansacOptions opt;
  opt.min_radius_m = 0.05;  // the truth is 0.035
  opt.max_radius_m = 0.10;
  const CylinderRansacResult r = RansacCylinder(s.points, s.normals, opt);
  if (r.success) {
    EXPECT_GE(r.cylinder.radius, 0.05);
    EXPECT_LT(r.num_inliers, 300);
  }
}

TEST(CylinderRansacTest, GateRejectsEverything) {
  const Scene s = MakeScene(300, 0, 0.001, 7);
  const CylinderRansacResult r =
      RansacCylinder(s.points, s.normals, CylinderRansacOptions(),
                     [](const Cylinder&) { return false; });
  EXPECT_FALSE(r.success);
  EXPECT_EQ(r.num_valid_hypotheses, 0);
}

TEST(CylinderRansacTest, TooFewPoints) {
  const CylinderRansacResult r =
      RansacCylinder({Eigen::Vector3d::Zero()}, {Eigen::Vector3d::UnitZ()},
                     CylinderRansacOptions());
  EXPECT_FALSE(r.success);
}

TEST(CylinderRansacTest, RejectsBadInputAndOptions) {
  const Scene s = MakeScene(50, 0, 0.001, 8);
  EXPECT_THROW(RansacCylinder(s.points, {}, CylinderRansacOptions()),
               std::invalid_argument);
  std::vector<Eigen::Vector3d> short_normals(3, Eigen::Vector3d::UnitZ());
  EXPECT_THROW(RansacCylinder(s.points, short_normals, CylinderRansacOptions()),
               std::invalid_argument);
  auto expect_field = [](CylinderRansacOptions o, const std::string& field) {
    test::ExpectInvalidArgumentNaming([&] { o.Check(); }, field);
  };
  CylinderRansacOptions o;
  o.min_radius_m = 0;
  expect_field(o, "min_radius_m");
  o = {};
  o.max_radius_m = o.min_radius_m;
  expect_field(o, "max_radius_m");
  o = {};
  o.inlier_threshold_m = -1;
  expect_field(o, "inlier_threshold_m");
  o = {};
  o.confidence = 1.0;
  expect_field(o, "confidence");
  o = {};
  o.max_iterations = 10;
  o.min_iterations = 20;
  expect_field(o, "max_iterations");
  CylinderRefineOptions ro;
  ro.loss_scale_m = 0;
  EXPECT_THROW(ro.Check(), std::invalid_argument);
}

TEST(CylinderRansacTest, PcaNormalsOfAPlane) {
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 20; ++i) {
    for (int j = 0; j < 20; ++j) pts.emplace_back(0.01 * i, 0.01 * j, 1.0);
  }
  const auto normals = EstimateNormalsPca(pts, 0.025);
  for (const auto& n : normals) EXPECT_NEAR(std::abs(n.z()), 1.0, 1e-9);
  EXPECT_THROW(EstimateNormalsPca(pts, 0.0), std::invalid_argument);
}

}  // namespace
}  // namespace treemorph
