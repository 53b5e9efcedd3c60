#include "semantic/trunk_cost_functions.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "colmap_ext/camera_models.h"
#include "semantic/cylinder.h"
#include "semantic/trunk_fit.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

Cylinder TestCylinder() {
  Cylinder c;
  c.point = Eigen::Vector3d(0.03, 0.01, 0.7);
  c.axis = Eigen::Vector3d(0.08, -1.0, 0.15).normalized();
  c.radius = 0.032;
  return c;
}

struct Params {
  double axis[3], offset[2], radius;
  Eigen::Vector3d origin0, e1, e2;
};

Params ParamsAt(const Cylinder& c) {
  Params p;
  for (int i = 0; i < 3; ++i) p.axis[i] = c.axis(i);
  p.offset[0] = p.offset[1] = 0.0;
  p.radius = c.radius;
  p.origin0 = c.point;
  OrthonormalBasis(c.axis, &p.e1, &p.e2);
  return p;
}

TEST(TrunkCostFunctionsTest, PointCostZeroAtTruthAndSignedDistance) {
  const Cylinder c = TestCylinder();
  Params p = ParamsAt(c);
  Eigen::Vector3d e1, e2;
  OrthonormalBasis(c.axis, &e1, &e2);
  for (double a = 0; a < 6.28; a += 0.5) {
    const Eigen::Vector3d n = std::cos(a) * e1 + std::sin(a) * e2;
    for (double delta : {0.0, 0.004, -0.003}) {
      const Eigen::Vector3d x =
          c.point + 0.05 * c.axis + (c.radius + delta) * n;
      CylinderPointDistanceCost cost(x, p.origin0, p.e1, p.e2, 2.0);
      double r;
      ASSERT_TRUE(cost(p.axis, p.offset, &p.radius, &r));
      EXPECT_NEAR(r, 2.0 * delta, 1e-12);
    }
  }
}

TEST(TrunkCostFunctionsTest, LineCostZeroAtTruth) {
  const Cylinder c = TestCylinder();
  Params p = ParamsAt(c);
  Eigen::Vector3d np, nm;
  ASSERT_TRUE(ProjectedCylinderBoundaries(c, &np, &nm));
  for (const Eigen::Vector3d& n : {np, nm}) {
    CylinderBoundaryLineCost cost(n, p.origin0, p.e1, p.e2, 600.0);
    double r[3];
    ASSERT_TRUE(cost(p.axis, p.offset, &p.radius, r));
    for (double v : r) EXPECT_NEAR(v, 0.0, 1e-10);
  }
  // The tangent planes contain the camera centre and touch the cylinder:
  // their distance to the axis equals the radius.
  for (const Eigen::Vector3d& n : {np, nm}) {
    EXPECT_NEAR(std::abs(n.dot(c.point)), c.radius, 1e-12);
    EXPECT_NEAR(std::abs(n.dot(c.axis)), 0.0, 1e-12);
    EXPECT_GT(n.dot(c.point), 0.0);  // axis on the positive side
  }
  // Camera inside the cylinder: no boundary.
  Cylinder inside = c;
  inside.radius = 1.0;
  EXPECT_FALSE(ProjectedCylinderBoundaries(inside, &np, &nm));
}

// Autodiff Jacobians against central differences at perturbed parameters.
template <typename Functor, int kResiduals>
void CompareJacobians(const Functor& functor, const Params& at) {
  ceres::AutoDiffCostFunction<Functor, kResiduals, 3, 2, 1> autodiff(
      new Functor(functor));
  ceres::NumericDiffCostFunction<Functor, ceres::CENTRAL, kResiduals, 3, 2, 1>
      numeric(new Functor(functor));
  Params p = at;
  const double* params[3] = {p.axis, p.offset, &p.radius};
  test::ExpectJacobiansMatch(
      autodiff, numeric, params,
      {1e-6, test::JacobianTolerance::Scale::kBlockMax, 1e-12});
}

TEST(TrunkCostFunctionsTest, AutodiffMatchesNumericJacobians) {
  std::mt19937 rng(4);
  std::normal_distribution<double> g(0.0, 1.0);
  const Cylinder c = TestCylinder();
  Eigen::Vector3d np, nm;
  ASSERT_TRUE(ProjectedCylinderBoundaries(c, &np, &nm));
  for (int trial = 0; trial < 10; ++trial) {
    Params p = ParamsAt(c);
    for (double& a : p.axis) a += 0.05 * g(rng);
    p.offset[0] = 0.005 * g(rng);
    p.offset[1] = 0.005 * g(rng);
    p.radius += 0.003 * g(rng);
    const Eigen::Vector3d x =
        c.point + Eigen::Vector3d(0.02 * g(rng), 0.05 * g(rng), -0.03);
    CompareJacobians<CylinderPointDistanceCost, 1>(
        CylinderPointDistanceCost(x, p.origin0, p.e1, p.e2, 3.0), p);
    CompareJacobians<CylinderBoundaryLineCost, 3>(
        CylinderBoundaryLineCost(trial % 2 ? np : nm, p.origin0, p.e1, p.e2,
                                 600.0),
        p);
  }
}

// The segment term in pixels, against hand-computed distances: a pinhole
// camera with f = 600 px; the observed segment (60 px long) lies on the
// projected boundary -> zero; moved 2 px along the boundary's normal ->
// both residuals 2 px x weight; turned by phi about its middle -> the
// residuals are +-(L / (2 sqrt(3))) sin(phi) x weight, and their mean
// square equals the mean squared distance along the segment (the Gauss
// nodes integrate it exactly).
TEST(TrunkCostFunctionsTest, SegmentCostIsPixelDistanceOfTheSegment) {
  const Cylinder c = TestCylinder();
  Params p = ParamsAt(c);
  const double f = 600.0, cx = 319.5, cy = 239.5, w = 0.7;
  Eigen::Vector3d np, nm;
  ASSERT_TRUE(ProjectedCylinderBoundaries(c, &np, &nm));
  const Eigen::Matrix3d K =
      (Eigen::Matrix3d() << f, 0, cx, 0, f, cy, 0, 0, 1).finished();
  auto to_norm = [&](const Eigen::Vector2d& px) {
    return Eigen::Vector2d((px.x() - cx) / f, (px.y() - cy) / f);
  };
  for (const Eigen::Vector3d& n : {np, nm}) {
    Eigen::Vector3d l = K.transpose().inverse() * n;  // pixel line
    l /= l.head<2>().norm();
    const Eigen::Vector2d dir(-l(1), l(0));  // along the line
    const Eigen::Vector2d foot = -l(2) * l.head<2>();
    const Eigen::Vector2d mid = foot + dir * (240.0 - foot.y()) / dir.y();
    const double half = 30.0;
    auto eval = [&](const Eigen::Vector2d& a, const Eigen::Vector2d& b,
                    double r[2]) {
      CylinderBoundarySegmentCost cost(to_norm(a), to_norm(b), n, p.origin0,
                                       p.e1, p.e2, f, w);
      ASSERT_TRUE(cost(p.axis, p.offset, &p.radius, r));
    };
    double r[2];
    eval(mid - half * dir, mid + half * dir, r);
    EXPECT_NEAR(r[0], 0.0, 1e-9);
    EXPECT_NEAR(r[1], 0.0, 1e-9);
    const Eigen::Vector2d shift = 2.0 * l.head<2>();
    eval(mid - half * dir + shift, mid + half * dir + shift, r);
    EXPECT_NEAR(std::abs(r[0]), 2.0 * w, 1e-6);
    EXPECT_NEAR(r[0], r[1], 1e-6);
    const double phi = 0.1;
    const Eigen::Vector2d turned =
        std::cos(phi) * dir + std::sin(phi) * l.head<2>();
    eval(mid - half * turned, mid + half * turned, r);
    const double expect = half / std::sqrt(3.0) * std::sin(phi) * w;
    EXPECT_NEAR(std::abs(r[0]), expect, 1e-6);
    EXPECT_NEAR(r[0], -r[1], 1e-6);
    // Mean squared distance along the turned segment (d linear in t).
    double mean2 = 0.0;
    const int steps = 2000;
    for (int i = 0; i < steps; ++i) {
      const double t = -half + 2.0 * half * (i + 0.5) / steps;
      const Eigen::Vector2d q = mid + t * turned;
      const double d = w * (l(0) * q.x() + l(1) * q.y() + l(2));
      mean2 += d * d / steps;
    }
    EXPECT_NEAR(0.5 * (r[0] * r[0] + r[1] * r[1]), mean2, 1e-6);
  }
}

TEST(TrunkCostFunctionsTest, SegmentCostAutodiffMatchesNumericJacobians) {
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0.0, 1.0);
  const Cylinder c = TestCylinder();
  Eigen::Vector3d np, nm;
  ASSERT_TRUE(ProjectedCylinderBoundaries(c, &np, &nm));
  for (int trial = 0; trial < 10; ++trial) {
    Params p = ParamsAt(c);
    for (double& a : p.axis) a += 0.05 * g(rng);
    p.offset[0] = 0.005 * g(rng);
    p.offset[1] = 0.005 * g(rng);
    p.radius += 0.003 * g(rng);
    const Eigen::Vector3d& n = trial % 2 ? np : nm;
    // A segment near the boundary: two points of the plane, perturbed.
    const Eigen::Vector3d d = n.cross(Eigen::Vector3d::UnitX()).normalized();
    Eigen::Vector3d x1 = Eigen::Vector3d(0, 0, 1) - n * n.z() + 0.1 * d;
    Eigen::Vector3d x2 = x1 - 0.2 * d;
    const Eigen::Vector2d a(x1.x() / x1.z() + 0.003 * g(rng),
                            x1.y() / x1.z());
    const Eigen::Vector2d b(x2.x() / x2.z(), x2.y() / x2.z());
    CompareJacobians<CylinderBoundarySegmentCost, 2>(
        CylinderBoundarySegmentCost(a, b, n, p.origin0, p.e1, p.e2, 600.0,
                                    1.0),
        p);
  }
}

// The projected boundaries of a cylinder seen by a pinhole camera bound the
// rendered silhouette (ray casting, one ray per pixel centre): on every row
// the boundary line lies between the last pixel outside and the first
// pixel inside.
TEST(TrunkCostFunctionsTest, ProjectedBoundariesMatchRenderedSilhouette) {
  CameraIntrinsics cam;
  cam.model = CameraModelId::kPinhole;
  cam.width = 640;
  cam.height = 480;
  cam.params = {600.0, 600.0, 319.5, 239.5};
  const Cylinder c = TestCylinder();
  Eigen::Vector3d np, nm;
  ASSERT_TRUE(ProjectedCylinderBoundaries(c, &np, &nm));
  const Eigen::Matrix3d kinv_t = cam.K().transpose().inverse();
  const Eigen::Vector3d lp = kinv_t * np, lm = kinv_t * nm;
  int rows_checked = 0;
  for (int v = 0; v < cam.height; v += 7) {
    int first = -1, last = -1;
    for (int u = 0; u < cam.width; ++u) {
      const Eigen::Vector2d x = cam.CameraFromImage(Eigen::Vector2d(u, v));
      const Eigen::Vector3d ray = Eigen::Vector3d(x.x(), x.y(), 1).normalized();
      // Distance between the ray (through the origin) and the axis line.
      const Eigen::Vector3d w = ray.cross(c.axis);
      const double dist = std::abs(c.point.dot(w)) / w.norm();
      if (dist <= c.radius) {
        if (first < 0) first = u;
        last = u;
      }
    }
    if (first <= 0 || last >= cam.width - 1) continue;
    auto x_at = [&](const Eigen::Vector3d& l) {
      return -(l(1) * v + l(2)) / l(0);
    };
    const double xa = std::min(x_at(lp), x_at(lm));
    const double xb = std::max(x_at(lp), x_at(lm));
    EXPECT_GE(xa, first - 1.0) << "row " << v;
    EXPECT_LE(xa, first) << "row " << v;
    EXPECT_GE(xb, last) << "row " << v;
    EXPECT_LE(xb, last + 1.0) << "row " << v;
    ++rows_checked;
  }
  EXPECT_GT(rows_checked, 50);
}

}  // namespace
}  // namespace treemorph
