#include "morphology/fused_cloud.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "tests/test_support.h"

namespace treemorph {
namespace {

TEST(VoxelAccumulator, AveragesPositionColourAndSidePerVoxel) {
  VoxelAccumulator voxels(0.1);
  const uint8_t red[3] = {200, 10, 0}, blue[3] = {0, 10, 100};
  // Voxel [0, 0.1)^3: two front points and one back point.
  voxels.Add({0.01, 0.02, 0.03}, red, false);
  voxels.Add({0.03, 0.04, 0.05}, red, false);
  voxels.Add({0.05, 0.06, 0.07}, blue, true);
  // Voxel [0.3, 0.4) x [0, 0.1) x [-0.1, 0): back only.
  voxels.Add({0.35, 0.05, -0.05}, blue, true);
  EXPECT_EQ(voxels.size(), 2u);
  const PointCloud cloud = voxels.TakeCloud();
  ASSERT_EQ(cloud.size(), 2u);
  EXPECT_EQ(voxels.size(), 0u);
  for (size_t i = 0; i < cloud.size(); ++i) {
    const Eigen::Vector3d& p = cloud.positions[i];
    if (p.x() < 0.2) {
      // Fixed point of 1/65535 of a voxel: 1.5e-6 m.
      EXPECT_LT((p - Eigen::Vector3d(0.03, 0.04, 0.05)).norm(), 1e-5);
      EXPECT_EQ(cloud.colors[i][0], 133);  // (200 + 200 + 0) / 3
      EXPECT_EQ(cloud.colors[i][2], 33);   // (0 + 0 + 100) / 3
      EXPECT_EQ(cloud.sides[i], 0);        // 2 of 3 points from the front
    } else {
      EXPECT_LT((p - Eigen::Vector3d(0.35, 0.05, -0.05)).norm(), 1e-5);
      EXPECT_EQ(cloud.sides[i], 1);
    }
  }
}

TEST(VoxelAccumulator, GrowsPastItsFirstTableAndDropsFarOrNonFinitePoints) {
  VoxelAccumulator voxels(0.01);
  const uint8_t grey[3] = {90, 90, 90};
  const double nan = std::numeric_limits<double>::quiet_NaN();
  voxels.Add({nan, 0, 0}, grey, false);  // not the origin of the grid
  for (int i = 0; i < 1000; ++i) {
    for (int j = 0; j < 1000; ++j) {
      voxels.Add({0.01 * i + 0.005, 0.01 * j + 0.005, 0.0}, grey, false);
    }
  }
  EXPECT_EQ(voxels.size(), 1000000u);   // > 0.7 of the first 2^20 slots
  voxels.Add({400.0, 0.0, 0.0}, grey, false);  // 40000 voxels away
  EXPECT_EQ(voxels.num_out_of_range(), 2u);
  const PointCloud cloud = voxels.TakeCloud();
  EXPECT_EQ(cloud.size(), 1000000u);
}

TEST(FuseCloudOptions, CheckNamesTheField) {
  EXPECT_NO_THROW(FuseCloudOptions().Check());
  auto expect_bad = [](auto mutate, const std::string& field) {
    FuseCloudOptions o;
    mutate(&o);
    test::ExpectInvalidArgumentNaming([&] { o.Check(); }, field);
  };
  expect_bad([](FuseCloudOptions* o) { o->voxel_m = 0; }, "voxel_m");
  expect_bad([](FuseCloudOptions* o) { o->frame_stride = 0; }, "frame_stride");
  expect_bad([](FuseCloudOptions* o) { o->free_space_stride = 0; },
             "free_space_stride");
  expect_bad([](FuseCloudOptions* o) { o->max_depth_m = 0.05; },
             "max_depth_m");
  expect_bad([](FuseCloudOptions* o) { o->free_space.min_violations = 0; },
             "min_violations");
}

}  // namespace
}  // namespace treemorph
