#include "merge/icp_alignment.h"

#include <gtest/gtest.h>

#include <random>
#include "tests/test_support.h"

namespace treemorph {
namespace {

// Points on three non-parallel planes and a cylinder: rigidly determined.
std::vector<Eigen::Vector3d> Structure(uint64_t seed, int n) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < n; ++i) {
    const double a = u(rng), b = u(rng);
    switch (i % 4) {
      case 0:
        pts.emplace_back(2 * a, 2 * b, 0.1 * std::sin(3 * a));
        break;
      case 1:
        pts.emplace_back(0, 2 * a, b);
        break;
      case 2:
        pts.emplace_back(2 * a, 0, b);
        break;
      default: {
        const double phi = 2 * M_PI * a;
        pts.emplace_back(1 + 0.1 * std::cos(phi), 1 + 0.1 * std::sin(phi), b);
      }
    }
  }
  return pts;
}

TEST(IcpAlignment, RecoversASmallRigidOffset) {
  const std::vector<Eigen::Vector3d> target = Structure(1, 20000);
  // The source: the same surfaces sampled anew, moved by source_from_target.
  const Rigid3d source_from_target(
      Eigen::Matrix3d(
          Eigen::AngleAxisd(0.02, Eigen::Vector3d(0.2, 0.3, 1).normalized())),
      Eigen::Vector3d(0.03, -0.02, 0.01));
  std::vector<Eigen::Vector3d> source;
  for (const auto& p : Structure(2, 20000))
    source.push_back(source_from_target * p);
  IcpOptions o;
  o.voxel_size_m = 0.01;
  const IcpResult r = AlignPointCloudsIcp(source, target, o);
  EXPECT_TRUE(r.converged);
  const Rigid3d err = r.target_from_source * source_from_target;
  EXPECT_LT(err.translation.norm(), 0.003);
  EXPECT_LT(Eigen::AngleAxisd(err.rotation).angle(), 0.002);
  EXPECT_GT(r.num_source, 1000u);
}

TEST(IcpAlignment, VoxelDownsampleAveragesEachCell) {
  const std::vector<Eigen::Vector3d> pts = {
      {0.01, 0.01, 0.01}, {0.03, 0.03, 0.03}, {0.5, 0.5, 0.5}};
  const auto out = VoxelDownsample(pts, 0.1);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_NEAR(out[0].x(), 0.02, 1e-12);
  EXPECT_NEAR(out[1].x(), 0.5, 1e-12);
}

TEST(IcpAlignment, OptionsCheckNamesTheField) {
  IcpOptions o;
  o.max_correspondence_distance_m = 0;
  test::ExpectInvalidArgumentNaming([&] { o.Check(); },
                                    "max_correspondence_distance_m");
  EXPECT_THROW(AlignPointCloudsIcp({}, Structure(1, 10)),
               std::invalid_argument);
}

}  // namespace
}  // namespace treemorph
