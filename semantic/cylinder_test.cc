#include "semantic/cylinder.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace treemorph {
namespace {

struct Sample {
  Eigen::Vector3d p, n;
};

Cylinder RandomCylinder(std::mt19937* rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_real_distribution<double> r(0.02, 0.2);
  Cylinder c;
  c.axis = Eigen::Vector3d(u(*rng), u(*rng), u(*rng)).normalized();
  c.point = Eigen::Vector3d(u(*rng), u(*rng), u(*rng) + 2.0);
  c.radius = r(*rng);
  return c;
}

// A point on the surface at angle phi (around the axis) and height s, with
// its outward normal.
Sample SurfacePoint(const Cylinder& c, double phi, double s) {
  Eigen::Vector3d e1, e2;
  OrthonormalBasis(c.axis, &e1, &e2);
  const Eigen::Vector3d n = std::cos(phi) * e1 + std::sin(phi) * e2;
  return {c.point + s * c.axis + c.radius * n, n};
}

// Distance between the recovered and the true axis line at the true point.
double AxisOffset(const Cylinder& truth, const Cylinder& est) {
  const Eigen::Vector3d d = truth.point - est.point;
  return (d - d.dot(est.axis) * est.axis).norm();
}

TEST(CylinderTest, NinePointsExactOnRandomCylinders) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> phi(0.0, 2.0 * M_PI);
  std::uniform_real_distribution<double> s(-0.3, 0.3);
  for (int trial = 0; trial < 100; ++trial) {
    const Cylinder truth = RandomCylinder(&rng);
    std::vector<Eigen::Vector3d> pts;
    for (int i = 0; i < 9; ++i)
      pts.push_back(SurfacePoint(truth, phi(rng), s(rng)).p);
    const auto est = CylinderFromNinePoints(pts);
    ASSERT_TRUE(est.has_value()) << "trial " << trial;
    EXPECT_NEAR(std::abs(est->axis.dot(truth.axis)), 1.0, 1e-8);
    EXPECT_NEAR(est->radius, truth.radius, 1e-7 * (1 + truth.radius));
    EXPECT_LT(AxisOffset(truth, *est), 1e-7);
  }
}

TEST(CylinderTest, NinePointsLeastSquaresWithMorePoints) {
  std::mt19937 rng(12);
  std::uniform_real_distribution<double> phi(0.0, 2.0 * M_PI);
  std::uniform_real_distribution<double> s(-0.3, 0.3);
  const Cylinder truth = RandomCylinder(&rng);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 40; ++i)
    pts.push_back(SurfacePoint(truth, phi(rng), s(rng)).p);
  const auto est = CylinderFromNinePoints(pts);
  ASSERT_TRUE(est.has_value());
  EXPECT_NEAR(est->radius, truth.radius, 1e-7);
}

TEST(CylinderTest, TwoOrientedPointsExactOnRandomCylinders) {
  std::mt19937 rng(13);
  std::uniform_real_distribution<double> phi(0.0, 2.0 * M_PI);
  std::uniform_real_distribution<double> s(-0.3, 0.3);
  for (int trial = 0; trial < 100; ++trial) {
    const Cylinder truth = RandomCylinder(&rng);
    const double a = phi(rng);
    const Sample x1 = SurfacePoint(truth, a, s(rng));
    // Normals 0.3-2.8 rad apart (antiparallel normals are degenerate).
    const Sample x2 =
        SurfacePoint(truth, a + 0.3 + phi(rng) / (2 * M_PI) * 2.5, s(rng));
    // Inward normals work as well as outward ones.
    const Eigen::Vector3d n2 = trial % 2 ? -x2.n : x2.n;
    const Eigen::Vector3d n1 = trial % 2 ? -x1.n : x1.n;
    const auto est = CylinderFromTwoOrientedPoints(x1.p, n1, x2.p, n2);
    ASSERT_TRUE(est.has_value()) << "trial " << trial;
    EXPECT_NEAR(std::abs(est->axis.dot(truth.axis)), 1.0, 1e-10);
    EXPECT_NEAR(est->radius, truth.radius, 1e-10);
    EXPECT_LT(AxisOffset(truth, *est), 1e-10);
  }
}

TEST(CylinderTest, DegenerateSamplesAreRejected) {
  const Eigen::Vector3d n(0, 0, -1);
  EXPECT_FALSE(CylinderFromTwoOrientedPoints(Eigen::Vector3d(0, 0, 1), n,
                                             Eigen::Vector3d(0.1, 0, 1), n)
                   .has_value());
  // Normals pointing to opposite sides of the centre (inconsistent).
  EXPECT_FALSE(CylinderFromTwoOrientedPoints(
                   Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0),
                   Eigen::Vector3d(0, 1, 0), Eigen::Vector3d(0, -1, 0))
                   .has_value());
  std::vector<Eigen::Vector3d> eight(8, Eigen::Vector3d::Zero());
  EXPECT_FALSE(CylinderFromNinePoints(eight).has_value());
  // Nine points on a sphere are not on any cylinder.
  std::vector<Eigen::Vector3d> sphere;
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0, 1);
  for (int i = 0; i < 9; ++i) {
    sphere.push_back(Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized());
  }
  EXPECT_FALSE(CylinderFromNinePoints(sphere).has_value());
}

// Robustness of the two minimal solvers on what a depth camera sees: a thin
// trunk (r = 3 cm) at 0.7 m, points on the visible 140 degree arc over 10 cm
// of height, depth noise 1.5 mm, normals from a local plane fit (about 4
// degrees of noise). A sample "succeeds" when its radius is within 5 mm and
// its axis within 10 degrees. Reports the rates; the solver with normals
// must be at least as robust (the reason it is the default).
TEST(CylinderTest, SolverRobustness) {
  std::mt19937 rng(21);
  std::uniform_real_distribution<double> phi(-70.0 * M_PI / 180,
                                             70.0 * M_PI / 180);
  std::uniform_real_distribution<double> s(-0.05, 0.05);
  std::normal_distribution<double> noise(0.0, 0.0015);
  std::normal_distribution<double> nnoise(0.0,
                                          4.0 * M_PI / 180.0 / std::sqrt(2.0));
  Cylinder truth;
  truth.point = Eigen::Vector3d(0, 0, 0.73);
  truth.axis = Eigen::Vector3d(0, -1, 0.1).normalized();
  truth.radius = 0.03;
  auto noisy = [&](double a) {
    // Angle measured from the direction towards the camera.
    Sample x = SurfacePoint(truth, a - M_PI / 2, s(rng));
    x.p += noise(rng) * x.n;
    Eigen::Vector3d e1, e2;
    OrthonormalBasis(x.n, &e1, &e2);
    x.n = (x.n + nnoise(rng) * e1 + nnoise(rng) * e2).normalized();
    return x;
  };
  auto ok = [&](const std::optional<Cylinder>& c) {
    return c && std::abs(c->radius - truth.radius) < 0.005 &&
           std::abs(c->axis.dot(truth.axis)) > std::cos(10 * M_PI / 180);
  };
  const int trials = 2000;
  int nine_ok = 0, two_ok = 0;
  for (int t = 0; t < trials; ++t) {
    std::vector<Eigen::Vector3d> pts;
    for (int i = 0; i < 9; ++i) pts.push_back(noisy(phi(rng)).p);
    nine_ok += ok(CylinderFromNinePoints(pts)) ? 1 : 0;
    const Sample a = noisy(phi(rng)), b = noisy(phi(rng));
    two_ok += ok(CylinderFromTwoOrientedPoints(a.p, a.n, b.p, b.n)) ? 1 : 0;
  }
  std::printf(
      "[ robustness ] good samples: nine-point %.1f%%, two oriented "
      "points %.1f%%\n",
      100.0 * nine_ok / trials, 100.0 * two_ok / trials);
  EXPECT_GE(two_ok, nine_ok);
  EXPECT_GT(two_ok, trials / 10);
}

TEST(CylinderTest, CanonicalAndExtent) {
  Cylinder c;
  c.point = Eigen::Vector3d(0, 0, 5);
  c.axis = Eigen::Vector3d(0, 0, 2);
  c.radius = 1;
  const Cylinder k = CanonicalCylinder(c, Eigen::Vector3d(3, 0, 1));
  EXPECT_NEAR(k.point.z(), 1.0, 1e-12);
  EXPECT_NEAR(k.axis.norm(), 1.0, 1e-12);
  double lo, hi;
  AxialExtent(k, {Eigen::Vector3d(1, 0, 0.5), Eigen::Vector3d(0, 1, 2.5)}, &lo,
              &hi);
  EXPECT_NEAR(lo, -0.5, 1e-12);
  EXPECT_NEAR(hi, 1.5, 1e-12);
}

// A 120-degree arc of a 5 cm circle 14 m from the origin (a pole's
// cross-section in world coordinates): exact points give the circle to
// rounding; collinear or too few points are refused.
TEST(CylinderTest, AlgebraicCircleFarFromTheOrigin) {
  const Eigen::Vector2d centre(7.3, -12.1);
  std::vector<Eigen::Vector2d> arc;
  for (int k = 0; k <= 40; ++k) {
    const double a = -M_PI / 3 + k * (2 * M_PI / 3) / 40;
    arc.push_back(centre + 0.05 * Eigen::Vector2d(std::cos(a), std::sin(a)));
  }
  Eigen::Vector2d c;
  double r = 0;
  ASSERT_TRUE(FitCircleAlgebraic(arc, &c, &r));
  EXPECT_LT((c - centre).norm(), 1e-9);
  EXPECT_NEAR(r, 0.05, 1e-9);
  const std::vector<Eigen::Vector2d> line = {{0, 0}, {1, 1}, {2, 2}, {3, 3}};
  EXPECT_FALSE(FitCircleAlgebraic(line, &c, &r));
  EXPECT_FALSE(FitCircleAlgebraic({arc[0], arc[1]}, &c, &r));
}

}  // namespace
}  // namespace treemorph
