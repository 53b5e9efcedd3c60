#include "merge/semantic_ba_cost_functions.h"

#include <ceres/numeric_diff_cost_function.h>
#include <gtest/gtest.h>

#include <memory>
#include <random>

#include "tests/test_support.h"

namespace treemorph {
namespace {

struct Poses {
  double q[4], t[3];    // cam_from_world (w, x, y, z)
  double aa[3], ts[3];  // object_from_world
  Rigid3d cam_from_world, object_from_world;
};

Poses RandomPoses(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  Poses p;
  const Eigen::Quaterniond q =
      Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized();
  p.cam_from_world = Rigid3d(q, Eigen::Vector3d(n(rng), n(rng), n(rng)));
  QuaternionToColmap(q, p.q);
  for (int k = 0; k < 3; ++k) p.t[k] = p.cam_from_world.translation[k];
  const Eigen::Vector3d aa(n(rng), n(rng), n(rng));
  p.object_from_world =
      Rigid3d(Eigen::Matrix3d(Eigen::AngleAxisd(aa.norm(), aa.normalized())),
              Eigen::Vector3d(n(rng), n(rng), n(rng)));
  for (int k = 0; k < 3; ++k) {
    p.aa[k] = aa[k];
    p.ts[k] = p.object_from_world.translation[k];
  }
  return p;
}

// The camera-frame point that sits at x_object in the object frame.
Eigen::Vector3d CameraPoint(const Poses& p, const Eigen::Vector3d& x_object) {
  return p.cam_from_world * (p.object_from_world.Inverse() * x_object);
}

double Evaluate(ceres::CostFunction* cost, Poses& p) {
  double* params[4] = {p.q, p.t, p.aa, p.ts};
  double r = 0;
  EXPECT_TRUE(cost->Evaluate(params, &r, nullptr));
  delete cost;
  return r;
}

TEST(SemanticBaCost, CylinderIsZeroOnTheSurfaceAndLinearInTheDistance) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  const double radius = 0.035, lambda = 4e4;
  for (int trial = 0; trial < 20; ++trial) {
    Poses p = RandomPoses(rng);
    const double phi = M_PI * u(rng), s = u(rng);
    const Eigen::Vector3d dir(0, std::cos(phi), std::sin(phi));
    const Eigen::Vector3d on = Eigen::Vector3d(s, 0, 0) + radius * dir;
    EXPECT_NEAR(Evaluate(SemanticCylinderCost::Create(CameraPoint(p, on),
                                                      radius, lambda),
                         p),
                0.0, 1e-9);
    // Outside and inside: sqrt(lambda) * signed distance, linear in it.
    for (double d : {0.001, 0.01, 0.02, -0.01}) {
      const Eigen::Vector3d x = Eigen::Vector3d(s, 0, 0) + (radius + d) * dir;
      EXPECT_NEAR(Evaluate(SemanticCylinderCost::Create(CameraPoint(p, x),
                                                        radius, lambda),
                           p),
                  std::sqrt(lambda) * d, 1e-8);
      EXPECT_NEAR(CylinderLossPhi1(x, radius), d, 1e-12);
    }
    // Moving along the axis (object x) changes nothing.
    const Eigen::Vector3d along = on + Eigen::Vector3d(0.7, 0, 0);
    EXPECT_NEAR(Evaluate(SemanticCylinderCost::Create(CameraPoint(p, along),
                                                      radius, lambda),
                         p),
                0.0, 1e-9);
  }
}

TEST(SemanticBaCost, PlaneIsZeroInsideTheSlabAndLinearOutside) {
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(-1, 1);
  const double t_s = 0.02, lambda = 1e4;
  for (int trial = 0; trial < 20; ++trial) {
    Poses p = RandomPoses(rng);
    const double x1 = u(rng), x2 = u(rng);
    for (double x3 : {0.0, 0.019, -0.019, 0.01}) {
      const Eigen::Vector3d x(x1, x2, x3);
      EXPECT_NEAR(
          Evaluate(SemanticPlaneCost::Create(CameraPoint(p, x), t_s, lambda),
                   p),
          0.0, 1e-9)
          << x3;
      EXPECT_EQ(PlaneLossPhi0(x, t_s), 0.0);
    }
    for (double d : {0.001, 0.01, 0.05}) {
      for (double sign : {1.0, -1.0}) {
        const Eigen::Vector3d x(x1, x2, sign * (t_s + d));
        EXPECT_NEAR(
            Evaluate(SemanticPlaneCost::Create(CameraPoint(p, x), t_s, lambda),
                     p),
            std::sqrt(lambda) * d, 1e-8);
        EXPECT_NEAR(PlaneLossPhi0(x, t_s), d, 1e-12);
      }
    }
  }
  // t_s = 0 is a plain point-to-plane distance.
  EXPECT_NEAR(PlaneLossPhi0(Eigen::Vector3d(0, 0, -0.3), 0.0), 0.3, 1e-15);
}

// Takes ownership of both cost functions.
void CompareJacobians(ceres::CostFunction* autodiff,
                      ceres::CostFunction* numeric, Poses& p) {
  const std::unique_ptr<ceres::CostFunction> a(autodiff), n(numeric);
  const double* params[4] = {p.q, p.t, p.aa, p.ts};
  test::ExpectJacobiansMatch(
      *a, *n, params,
      {1e-6, test::JacobianTolerance::Scale::kAtLeastOne, 1e-12});
}

TEST(SemanticBaCost, AutodiffJacobiansMatchNumericOnes) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 10; ++trial) {
    Poses p = RandomPoses(rng);
    // Cylinder: a point off the surface (not on the axis).
    const Eigen::Vector3d xc =
        CameraPoint(p, Eigen::Vector3d(u(rng), 0.05 + 0.02 * u(rng), 0.04));
    CompareJacobians(
        SemanticCylinderCost::Create(xc, 0.03, 4e4),
        new ceres::NumericDiffCostFunction<SemanticCylinderCost, ceres::CENTRAL,
                                           1, 4, 3, 3, 3>(
            new SemanticCylinderCost(xc, 0.03, 4e4)),
        p);
    // Plane: points above and below the slab (away from the kinks).
    for (double x3 : {0.05, -0.07}) {
      const Eigen::Vector3d xp =
          CameraPoint(p, Eigen::Vector3d(u(rng), u(rng), x3));
      CompareJacobians(
          SemanticPlaneCost::Create(xp, 0.02, 4e4),
          new ceres::NumericDiffCostFunction<SemanticPlaneCost, ceres::CENTRAL,
                                             1, 4, 3, 3, 3>(
              new SemanticPlaneCost(xp, 0.02, 4e4)),
          p);
    }
    // Inside the slab the Jacobian is zero.
    const Eigen::Vector3d xi = CameraPoint(p, Eigen::Vector3d(0.1, 0.2, 0.005));
    CompareJacobians(
        SemanticPlaneCost::Create(xi, 0.02, 4e4),
        new ceres::NumericDiffCostFunction<SemanticPlaneCost, ceres::CENTRAL, 1,
                                           4, 3, 3, 3>(
            new SemanticPlaneCost(xi, 0.02, 4e4)),
        p);
  }
}

}  // namespace
}  // namespace treemorph

namespace treemorph {
namespace {

// The pre-alignment term: sqrt(lambda) times the perpendicular offset of
// the point from the object's x axis, whatever its position along it.
TEST(SemanticBaCost, AxisTermIsThePerpendicularOffsetFromTheObjectAxis) {
  std::mt19937_64 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    Poses p = RandomPoses(rng);
    const double lambda = 1.0 / (0.005 * 0.005);
    const Eigen::Vector3d x_object(0.7 * trial - 3, 0.02, -0.015);
    ceres::CostFunction* cost =
        SemanticAxisCost::Create(CameraPoint(p, x_object), lambda);
    double* params[4] = {p.q, p.t, p.aa, p.ts};
    double r[2];
    ASSERT_TRUE(cost->Evaluate(params, r, nullptr));
    delete cost;
    EXPECT_NEAR(r[0], std::sqrt(lambda) * 0.02, 1e-6);
    EXPECT_NEAR(r[1], std::sqrt(lambda) * -0.015, 1e-6);
  }
}

}  // namespace
}  // namespace treemorph
