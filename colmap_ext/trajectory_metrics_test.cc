#include "colmap_ext/trajectory_metrics.h"

#include <gtest/gtest.h>

#include <random>

namespace treemorph {
namespace {

std::vector<Eigen::Vector3d> Trajectory(std::mt19937_64& rng, int n) {
  std::normal_distribution<double> g(0, 1);
  std::vector<Eigen::Vector3d> c;
  for (int i = 0; i < n; ++i) {
    c.emplace_back(0.1 * i, 1.3 + 0.05 * g(rng), 1.0 + 0.2 * std::sin(0.3 * i));
  }
  return c;
}

TEST(TrajectoryMetrics, RecoversKnownSimilarityExactly) {
  std::mt19937_64 rng(1);
  const auto truth = Trajectory(rng, 40);
  Sim3d t;
  t.scale = 0.42;
  t.rotation = Eigen::Quaterniond(
      Eigen::AngleAxisd(1.1, Eigen::Vector3d(0.3, -1, 0.2).normalized()));
  t.translation = Eigen::Vector3d(3, -1, 2);
  std::vector<Eigen::Vector3d> est;
  for (const auto& c : truth) est.push_back(t * c);
  const TrajectoryError sim = ComputeTrajectoryError(est, truth, true);
  EXPECT_LT(sim.ate_rms_m, 1e-12);
  EXPECT_NEAR(sim.truth_from_estimate.scale, 1 / 0.42, 1e-12);
  EXPECT_NEAR(sim.scale_error_percent, 100 * (1 / 0.42 - 1), 1e-9);
  // SE(3) cannot absorb the scale: the error is large.
  const TrajectoryError rigid = ComputeTrajectoryError(est, truth, false);
  EXPECT_GT(rigid.ate_rms_m, 0.3);
}

TEST(TrajectoryMetrics, RigidAlignmentOfNoisyMetricTrajectory) {
  std::mt19937_64 rng(2);
  std::normal_distribution<double> g(0, 1);
  const auto truth = Trajectory(rng, 200);
  const double sigma = 0.002;
  const Rigid3d t(
      Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ())),
      Eigen::Vector3d(1, 2, 3));
  std::vector<Eigen::Vector3d> est;
  for (const auto& c : truth) {
    est.push_back(t * c + sigma * Eigen::Vector3d(g(rng), g(rng), g(rng)));
  }
  const TrajectoryError e = ComputeTrajectoryError(est, truth, false);
  // RMS of 3D isotropic noise is sigma*sqrt(3), less the 6 fitted dof.
  EXPECT_NEAR(e.ate_rms_m, sigma * std::sqrt(3.0),
              0.2 * sigma * std::sqrt(3.0));
  EXPECT_LT(std::abs(e.scale_error_percent), 0.1);
}

TEST(TrajectoryMetrics, RejectsBadInput) {
  std::vector<Eigen::Vector3d> a(2, Eigen::Vector3d::Zero()), b(3);
  EXPECT_THROW(AlignPoints(a, b, true), std::invalid_argument);
  EXPECT_THROW(AlignPoints(a, a, true), std::invalid_argument);
  std::vector<Eigen::Vector3d> same(5, Eigen::Vector3d::Ones());
  EXPECT_THROW(AlignPoints(same, same, true), std::invalid_argument);
}

}  // namespace
}  // namespace treemorph
