#include "morphology/surface_smoothing.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "morphology/alpha_shape.h"

namespace treemorph {
namespace {

// A crown-sized sphere's surface (radius 0.44 m, 0.357 m^3) sampled like a
// fused cloud: one point per 2 cm voxel of the surface, each displaced
// along the normal by Gaussian noise of `sigma`.
std::vector<Eigen::Vector3d> NoisySphere(double radius, double sigma,
                                         uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0, sigma);
  const int n = static_cast<int>(4 * M_PI * radius * radius / (0.02 * 0.02));
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - (i + 0.5) * 2.0 / n;
    const double r = std::sqrt(1.0 - z * z);
    const Eigen::Vector3d u(r * std::cos(golden * i), r * std::sin(golden * i),
                            z);
    points.push_back((radius + noise(rng)) * u);
  }
  return points;
}

double HullVolume(const std::vector<Eigen::Vector3d>& points) {
  return AlphaShape(points).ConvexHullVolume();
}

// The bias this step removes: 8 mm of surface noise (the fused clouds' 7-8
// mm) inflates the hull by 9 %. A 3 cm neighbourhood on this single-layer
// 2 cm sampling holds about 7 points, so the noise drops by about sqrt(7)
// and the bias with it, to about 3 % (fused clouds are thicker than one
// layer, with more neighbours: their bias drops further, see bench/).
TEST(SurfaceSmoothingTest, NoisyCrownHullBiasIsRemoved) {
  const double radius = 0.44;
  const double truth = 4.0 / 3.0 * M_PI * std::pow(radius, 3);
  const std::vector<Eigen::Vector3d> raw = NoisySphere(radius, 0.008, 1);
  const double raw_error = HullVolume(raw) / truth - 1;
  const double smoothed_error =
      HullVolume(SmoothSurfaceNoise(raw, 0.03)) / truth - 1;
  std::printf("hull error: raw %+.1f %%, smoothed %+.1f %%\n",
              100 * raw_error, 100 * smoothed_error);
  EXPECT_GT(raw_error, 0.07);
  EXPECT_GT(smoothed_error, 0.0);
  EXPECT_LT(smoothed_error, 0.4 * raw_error);
}

// Without noise the shape stays: a sphere within 1 % and a box (sharp
// corners and edges, the worst case for a neighbourhood mean) within 3 %.
TEST(SurfaceSmoothingTest, NoiseFreeShapesKeepTheirVolume) {
  const double radius = 0.44;
  const double sphere = 4.0 / 3.0 * M_PI * std::pow(radius, 3);
  EXPECT_NEAR(HullVolume(SmoothSurfaceNoise(NoisySphere(radius, 0, 2), 0.03)) /
                  sphere,
              1.0, 0.01);
  // Surface of the box 0.8 x 0.6 x 0.5 m on a 2 cm grid.
  std::vector<Eigen::Vector3d> box;
  const Eigen::Vector3d size(0.8, 0.6, 0.5);
  for (int i = 0; i <= 40; ++i)
    for (int j = 0; j <= 30; ++j)
      for (int k = 0; k <= 25; ++k) {
        if (i > 0 && i < 40 && j > 0 && j < 30 && k > 0 && k < 25) continue;
        box.emplace_back(0.02 * i, 0.02 * j, 0.02 * k);
      }
  const double box_volume = size.prod();
  EXPECT_NEAR(HullVolume(box) / box_volume, 1.0, 1e-9);
  EXPECT_NEAR(HullVolume(SmoothSurfaceNoise(box, 0.03)) / box_volume, 1.0,
              0.03);
}

TEST(SurfaceSmoothingTest, NeighbourhoodMeanExactly) {
  // Three points on a line 2 cm apart and one far away.
  const std::vector<Eigen::Vector3d> p = {
      {0, 0, 0}, {0.02, 0, 0}, {0.04, 0, 0}, {1, 1, 1}};
  const std::vector<Eigen::Vector3d> s = SmoothSurfaceNoise(p, 0.03);
  ASSERT_EQ(s.size(), p.size());
  EXPECT_NEAR((s[0] - Eigen::Vector3d(0.01, 0, 0)).norm(), 0, 1e-12);
  EXPECT_NEAR((s[1] - Eigen::Vector3d(0.02, 0, 0)).norm(), 0, 1e-12);
  EXPECT_NEAR((s[2] - Eigen::Vector3d(0.03, 0, 0)).norm(), 0, 1e-12);
  EXPECT_EQ(s[3], p[3]);  // alone: itself
}

TEST(SurfaceSmoothingTest, OffAndNonFinitePoints) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<Eigen::Vector3d> p = {
      {0, 0, 0}, {nan, 0, 0}, {0.01, 0, 0}};
  const std::vector<Eigen::Vector3d> off = SmoothSurfaceNoise(p, 0);
  EXPECT_EQ(off[0], p[0]);
  EXPECT_EQ(off[2], p[2]);
  const std::vector<Eigen::Vector3d> s = SmoothSurfaceNoise(p, 0.03);
  EXPECT_TRUE(std::isnan(s[1].x()));
  EXPECT_NEAR(s[0].x(), 0.005, 1e-12);  // the NaN is nobody's neighbour
  EXPECT_NEAR(s[2].x(), 0.005, 1e-12);
  EXPECT_TRUE(SmoothSurfaceNoise({}, 0.03).empty());
}

}  // namespace
}  // namespace treemorph
