#include "colmap_ext/geometry.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace treemorph {
namespace {

Rigid3d RandomRigid(std::mt19937* rng) {
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  const Eigen::Vector3d axis =
      Eigen::Vector3d(unit(*rng), unit(*rng), unit(*rng)).normalized();
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI * unit(*rng), axis)),
                 Eigen::Vector3d(unit(*rng), unit(*rng), unit(*rng)) * 10.0);
}

Eigen::Vector3d RandomPoint(std::mt19937* rng) {
  std::uniform_real_distribution<double> unit(-5.0, 5.0);
  return Eigen::Vector3d(unit(*rng), unit(*rng), unit(*rng));
}

TEST(Geometry, QuaternionColmapOrderIsWFirst) {
  const double wxyz[4] = {0.5, -0.5, 0.5, 0.5};
  const Eigen::Quaterniond q = QuaternionFromColmap(wxyz);
  EXPECT_EQ(q.w(), 0.5);
  EXPECT_EQ(q.x(), -0.5);
  EXPECT_EQ(q.y(), 0.5);
  EXPECT_EQ(q.z(), 0.5);
  double back[4];
  QuaternionToColmap(q, back);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(back[i], wxyz[i]);
  // Not normalised: values are kept bit-exact.
  const double scaled[4] = {2, 0, 0, 0};
  EXPECT_EQ(QuaternionFromColmap(scaled).w(), 2.0);
  // 90 degrees about z maps x to y.
  const double z90[4] = {std::sqrt(0.5), 0, 0, std::sqrt(0.5)};
  EXPECT_NEAR((QuaternionFromColmap(z90) * Eigen::Vector3d::UnitX() -
               Eigen::Vector3d::UnitY())
                  .norm(),
              0, 1e-15);
}

TEST(Geometry, RigidInverseAndComposition) {
  std::mt19937 rng(42);
  for (int i = 0; i < 100; ++i) {
    const Rigid3d a_from_b = RandomRigid(&rng);
    const Rigid3d b_from_c = RandomRigid(&rng);
    const Eigen::Vector3d x = RandomPoint(&rng);
    // Inverse undoes the transform both ways.
    EXPECT_LT((a_from_b.Inverse() * (a_from_b * x) - x).norm(), 1e-12);
    EXPECT_LT((a_from_b * (a_from_b.Inverse() * x) - x).norm(), 1e-12);
    // Composition applies right to left.
    const Rigid3d a_from_c = a_from_b * b_from_c;
    EXPECT_LT((a_from_c * x - a_from_b * (b_from_c * x)).norm(), 1e-12);
    // (AB)^-1 = B^-1 A^-1.
    const Rigid3d c_from_a = b_from_c.Inverse() * a_from_b.Inverse();
    EXPECT_LT((a_from_c.Inverse() * x - c_from_a * x).norm(), 1e-12);
    // Distances are preserved.
    const Eigen::Vector3d y = RandomPoint(&rng);
    EXPECT_NEAR((a_from_b * x - a_from_b * y).norm(), (x - y).norm(), 1e-12);
    // The 3x4 and 4x4 matrices agree with operator*.
    EXPECT_LT((a_from_b.ToMatrix3x4() * x.homogeneous() - a_from_b * x).norm(),
              1e-12);
    EXPECT_LT(
        ((a_from_b.ToMatrix4() * x.homogeneous()).head<3>() - a_from_b * x)
            .norm(),
        1e-12);
    EXPECT_LT(
        (a_from_b.RotationMatrix().transpose() * a_from_b.RotationMatrix() -
         Eigen::Matrix3d::Identity())
            .norm(),
        1e-12);
  }
  // A non-unit quaternion acts as its normalised rotation.
  Rigid3d scaled(Eigen::Quaterniond(2, 0, 0, 2), Eigen::Vector3d(1, 0, 0));
  EXPECT_LT(
      (scaled * Eigen::Vector3d::UnitX() - Eigen::Vector3d(1, 1, 0)).norm(),
      1e-12);
}

TEST(Geometry, Sim3dInverse) {
  std::mt19937 rng(3);
  for (int i = 0; i < 20; ++i) {
    const Rigid3d r = RandomRigid(&rng);
    Sim3d s;
    s.scale = 0.5 + i;
    s.rotation = r.rotation;
    s.translation = r.translation;
    const Eigen::Vector3d x = RandomPoint(&rng);
    EXPECT_LT((s.Inverse() * (s * x) - x).norm(), 1e-10);
    EXPECT_NEAR((s * x - s * Eigen::Vector3d::Zero()).norm(),
                s.scale * x.norm(), 1e-10);
  }
}

TEST(Geometry, CylinderSignedDistance) {
  Cylinder c;
  c.point = Eigen::Vector3d(1, 2, 0);
  c.axis = Eigen::Vector3d::UnitZ();
  c.radius = 0.1;
  EXPECT_NEAR(c.SignedDistance(Eigen::Vector3d(1.1, 2, 5)), 0.0, 1e-15);
  EXPECT_NEAR(c.SignedDistance(Eigen::Vector3d(1, 2, -3)), -0.1, 1e-15);
  EXPECT_NEAR(c.SignedDistance(Eigen::Vector3d(1, 2.5, 0.7)), 0.4, 1e-15);
  // A tilted axis: distance measured perpendicular to it.
  Cylinder t;
  t.axis = Eigen::Vector3d(1, 0, 1).normalized();
  t.radius = 1.0;
  EXPECT_NEAR(t.SignedDistance(Eigen::Vector3d(3, 0, 3)), -1.0, 1e-12);
  EXPECT_NEAR(t.SignedDistance(Eigen::Vector3d(1, 0, -1)), std::sqrt(2.0) - 1,
              1e-12);
  EXPECT_NEAR(t.SignedDistance(Eigen::Vector3d(2, 3, 2)), 2.0, 1e-12);
}

TEST(Geometry, PlaneSignedDistance) {
  Plane p;
  p.point = Eigen::Vector3d(0, 0, 1);
  p.normal = Eigen::Vector3d::UnitZ();
  EXPECT_DOUBLE_EQ(p.SignedDistance(Eigen::Vector3d(5, -3, 3)), 2.0);
  EXPECT_DOUBLE_EQ(p.SignedDistance(Eigen::Vector3d(0, 0, 0.25)), -0.75);
  Plane tilted;
  tilted.normal = Eigen::Vector3d(1, 1, 0).normalized();
  EXPECT_NEAR(tilted.SignedDistance(Eigen::Vector3d(1, 1, 7)), std::sqrt(2.0),
              1e-15);
  EXPECT_NEAR(tilted.SignedDistance(Eigen::Vector3d(1, -1, 7)), 0.0, 1e-15);
}

}  // namespace
}  // namespace treemorph
