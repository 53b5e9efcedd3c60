#include "semantic/ground_plane.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include "tests/test_support.h"

namespace treemorph {
namespace {

constexpr double kDeg = M_PI / 180.0;

struct GroundScene {
  Plane ground;
  Eigen::Vector3d axis_prior;
  std::vector<Eigen::Vector3d> points;
};

// A tree's surroundings in a frame: ground (300 points, sigma 1 cm) tilted
// up to 6 degrees, a trunk (250 points), clutter above the ground (100),
// a few points below it (4, e.g. reflections), and a distractor with MORE
// points than the ground: a vertical wall of leaves (800) when `wall`, else
// a horizontal canopy layer, 3 cm thick at 1 m (800). The axis prior is the
// true normal perturbed by 3 degrees.
GroundScene MakeScene(bool wall, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> g(0.0, 1.0);
  GroundScene s;
  const Eigen::Vector3d tilt_axis(u(rng), u(rng), 0.0);
  const double tilt = 6.0 * kDeg * std::abs(u(rng));
  const Eigen::Matrix3d r =
      Eigen::AngleAxisd(tilt, tilt_axis.normalized()).toRotationMatrix();
  s.ground.normal = r * Eigen::Vector3d::UnitZ();
  s.ground.point = Eigen::Vector3d(0.1, -0.2, 0.05);
  auto world = [&](double x, double y, double z) {
    return Eigen::Vector3d(s.ground.point + r * Eigen::Vector3d(x, y, z));
  };
  for (int i = 0; i < 300; ++i) {
    s.points.push_back(world(0.75 * u(rng), 0.75 * u(rng), 0.01 * g(rng)));
  }
  for (int i = 0; i < 250; ++i) {
    const double a = M_PI * u(rng);
    s.points.push_back(
        world(0.04 * std::cos(a), 0.04 * std::sin(a), 0.4 + 0.4 * u(rng)));
  }
  for (int i = 0; i < 100; ++i) {
    s.points.push_back(world(0.75 * u(rng), 0.75 * u(rng), 1.0 + 0.9 * u(rng)));
  }
  for (int i = 0; i < 4; ++i) {
    s.points.push_back(world(0.75 * u(rng), 0.75 * u(rng), -0.3));
  }
  for (int i = 0; i < 800; ++i) {
    if (wall) {
      s.points.push_back(
          world(0.6 + 0.01 * g(rng), 0.75 * u(rng), 1.0 + 0.8 * u(rng)));
    } else {
      s.points.push_back(
          world(0.75 * u(rng), 0.75 * u(rng), 1.0 + 0.015 * u(rng)));
    }
  }
  Eigen::Vector3d perturb(g(rng), g(rng), g(rng));
  perturb -= perturb.dot(s.ground.normal) * s.ground.normal;
  s.axis_prior = (s.ground.normal + std::tan(3.0 * kDeg) * perturb.normalized())
                     .normalized();
  return s;
}

bool IsTrueGround(const GroundScene& s, const GroundPlaneResult& r) {
  if (r.status != GroundPlaneStatus::kOk) return false;
  const double angle =
      std::acos(std::clamp(r.plane.normal.dot(s.ground.normal), -1.0, 1.0));
  return angle < 3.0 * kDeg &&
         std::abs(r.plane.SignedDistance(s.ground.point)) < 0.02;
}

TEST(GroundPlaneTest, ModifiedRansacFindsGroundWherePlainFails) {
  const int trials = 60;
  int plain = 0, prior_only = 0, boundary_only = 0, modified = 0;
  double max_angle_deg = 0.0;
  for (int t = 0; t < trials; ++t) {
    const GroundScene s = MakeScene(t % 2 == 0, 100 + t);
    GroundPlaneOptions o;
    o.seed = t + 1;
    const GroundPlaneResult full =
        EstimateGroundPlane(s.points, s.axis_prior, o);
    if (IsTrueGround(s, full)) {
      ++modified;
      max_angle_deg = std::max(
          max_angle_deg,
          std::acos(std::min(1.0, full.plane.normal.dot(s.ground.normal))) /
              kDeg);
      EXPECT_GT(full.plane.normal.dot(s.axis_prior), 0.0);  // points up
      EXPECT_EQ(full.boundary_threshold_m, o.boundary_threshold_m);
    }
    GroundPlaneOptions p = o;
    p.use_axis_prior = false;
    p.use_boundary_condition = false;
    plain += IsTrueGround(s, EstimateGroundPlane(s.points, s.axis_prior, p));
    p.use_axis_prior = true;
    prior_only +=
        IsTrueGround(s, EstimateGroundPlane(s.points, s.axis_prior, p));
    p.use_axis_prior = false;
    p.use_boundary_condition = true;
    boundary_only +=
        IsTrueGround(s, EstimateGroundPlane(s.points, s.axis_prior, p));
  }
  std::printf(
      "[ ground ] true ground found in %d trials (wall / canopy layer with "
      "more points than the ground): plain RANSAC %.0f%%, axis prior only "
      "%.0f%%, boundary only %.0f%%, modified (both) %.0f%%; max normal "
      "error %.2f deg\n",
      trials, 100.0 * plain / trials, 100.0 * prior_only / trials,
      100.0 * boundary_only / trials, 100.0 * modified / trials, max_angle_deg);
  EXPECT_GE(modified, trials - 1);
  EXPECT_LE(plain, trials / 10);
  // The prior alone cannot reject the horizontal canopy layer.
  EXPECT_LE(prior_only, trials / 2 + 5);
}

TEST(GroundPlaneTest, GroundOnlyIsRecoveredPrecisely) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> g(0.0, 0.005);
  std::vector<Eigen::Vector3d> pts;
  const Eigen::Vector3d n = Eigen::Vector3d(0.05, -0.03, 1.0).normalized();
  Eigen::Vector3d e1 = n.cross(Eigen::Vector3d::UnitX()).normalized();
  const Eigen::Vector3d e2 = n.cross(e1);
  for (int i = 0; i < 500; ++i) {
    pts.push_back(u(rng) * e1 + u(rng) * e2 + g(rng) * n);
  }
  const GroundPlaneResult r =
      EstimateGroundPlane(pts, Eigen::Vector3d::UnitZ(), GroundPlaneOptions());
  ASSERT_EQ(r.status, GroundPlaneStatus::kOk);
  // 500 points over 2 x 2 m with 5 mm noise: normal precise to ~0.03 deg.
  EXPECT_GT(r.plane.normal.dot(n), std::cos(0.2 * kDeg));
  EXPECT_LT(std::abs(r.plane.SignedDistance(Eigen::Vector3d::Zero())), 0.002);
  EXPECT_NEAR(r.rms_distance_m, 0.005, 0.001);
  EXPECT_GT(r.num_inliers, 480);
}

TEST(GroundPlaneTest, StatusForTooFewPointsAndNoAdmissiblePlane) {
  EXPECT_EQ(EstimateGroundPlane({Eigen::Vector3d::Zero()},
                                Eigen::Vector3d::UnitZ(), GroundPlaneOptions())
                .status,
            GroundPlaneStatus::kTooFewPoints);
  // Only a vertical wall: nothing aligns with the prior.
  std::vector<Eigen::Vector3d> wall;
  for (int i = 0; i < 20; ++i) {
    for (int j = 0; j < 20; ++j) wall.emplace_back(0.0, 0.05 * i, 0.05 * j);
  }
  const GroundPlaneResult r =
      EstimateGroundPlane(wall, Eigen::Vector3d::UnitZ(), GroundPlaneOptions());
  EXPECT_EQ(r.status, GroundPlaneStatus::kNoPlane);
  EXPECT_STREQ(GroundPlaneStatusName(r.status), "no_plane");
}

TEST(GroundPlaneTest, RejectsBadOptionsAndPrior) {
  std::vector<Eigen::Vector3d> pts(10, Eigen::Vector3d::Zero());
  EXPECT_THROW(
      EstimateGroundPlane(pts, Eigen::Vector3d::Zero(), GroundPlaneOptions()),
      std::invalid_argument);
  auto expect_field = [](GroundPlaneOptions o, const std::string& field) {
    test::ExpectInvalidArgumentNaming([&] { o.Check(); }, field);
  };
  GroundPlaneOptions o;
  o.inlier_threshold_m = 0;
  expect_field(o, "inlier_threshold_m");
  o = {};
  o.max_axis_angle_deg = 90;
  expect_field(o, "max_axis_angle_deg");
  o = {};
  o.boundary_threshold_m = -1;
  expect_field(o, "boundary_threshold_m");
  o = {};
  o.max_below_fraction = 1;
  expect_field(o, "max_below_fraction");
  o = {};
  o.min_inliers = 2;
  expect_field(o, "min_inliers");
  o = {};
  o.confidence = 0;
  expect_field(o, "confidence");
}

}  // namespace
}  // namespace treemorph
