#include "morphology/build_trees.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "tests/synthetic_depth.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

GroundObject Ground(const Eigen::Vector3d& point, const Eigen::Vector3d& n) {
  GroundObject g;
  g.plane.point = point;
  g.plane.normal = n.normalized();
  return g;
}

TEST(MeanLocalGround, AveragesBothSidesWithTheBacksNormalTurned) {
  const GroundObject f = Ground({0, 0, 0.02}, {0.1, 0, 1});
  // The back's normal points down: it is turned before the sum.
  const GroundObject b = Ground({0.4, 0, -0.02}, {0.1, 0, -1});
  const std::optional<Plane> p = MeanLocalGround(&f, &b);
  ASSERT_TRUE(p.has_value());
  EXPECT_TRUE(p->point.isApprox(Eigen::Vector3d(0.2, 0, 0)));
  // (0.1, 0, 1) + (-0.1, 0, 1), normalised.
  EXPECT_TRUE(p->normal.isApprox(Eigen::Vector3d::UnitZ(), 1e-12));
  EXPECT_TRUE(MeanLocalGround(&f, nullptr)->normal.isApprox(f.plane.normal));
  EXPECT_TRUE(MeanLocalGround(nullptr, &b)->point.isApprox(b.plane.point));
  EXPECT_FALSE(MeanLocalGround(nullptr, nullptr).has_value());
}

// A vertical trunk (camera y is down, so the axis is world y) seen by three
// frames: the zero crossings inside the trunk's pixels lie on the trunk's
// surface to a fraction of a voxel, one per pixel whose ray meets it.
TEST(AddFusedSurfacePoints, FindsTheTrunkSurfaceAlongEachMaskedRay) {
  const CameraIntrinsics camera = test::TestCamera(160, 120);
  const CameraRays rays(camera);
  test::AnalyticScene scene;
  const Eigen::Vector3d centre(0.0, 0.0, 1.2);
  const double radius = 0.06;
  scene.cylinders.push_back({centre, Eigen::Vector3d::UnitY(), radius});
  scene.planes.push_back({Eigen::Vector3d(0, 0, 2.5), Eigen::Vector3d(0, 0, -1)});
  TsdfOptions to;
  to.voxel_size_m = 0.004;
  TsdfVolume volume(to);
  std::vector<Rigid3d> poses;
  for (double x : {-0.1, 0.0, 0.1}) poses.push_back(test::CameraAt({x, 0, 0}));
  std::vector<cv::Mat> depths(poses.size());
  std::vector<TsdfFrame> frames;
  for (size_t i = 0; i < poses.size(); ++i) {
    scene.Render(camera, poses[i], &depths[i]);
    frames.push_back({&depths[i], poses[i]});
  }
  volume.IntegrateFrames(frames, rays);

  // The mask: pixels of the middle frame whose depth is the trunk's.
  const cv::Mat& d = depths[1];
  cv::Mat mask = cv::Mat::zeros(d.size(), CV_8U);
  int num_masked = 0;
  for (int v = 0; v < d.rows; ++v) {
    for (int u = 0; u < d.cols; ++u) {
      // Away from the silhouette (grazing rays) and the image border.
      if (d.at<float>(v, u) > 0.0f && d.at<float>(v, u) < 1.2f - 0.5 * radius &&
          v > 5 && v < d.rows - 5) {
        mask.at<uint8_t>(v, u) = 1;
        ++num_masked;
      }
    }
  }
  ASSERT_GT(num_masked, 500);
  std::vector<Eigen::Vector3d> points;
  AddFusedSurfacePoints(volume, mask, rays, poses[1], centre.z(), 0.1,
                        &points);
  EXPECT_GE(points.size(), 0.98 * num_masked);
  EXPECT_LE(points.size(), static_cast<size_t>(num_masked));
  double max_error = 0.0;
  for (const Eigen::Vector3d& x : points) {
    const double r = std::hypot(x.x() - centre.x(), x.z() - centre.z());
    max_error = std::max(max_error, std::abs(r - radius));
  }
  EXPECT_LT(max_error, 0.25 * to.voxel_size_m);

  // Searched only within +-half_range_m of z0: a range ending in front of
  // the trunk finds nothing.
  std::vector<Eigen::Vector3d> none;
  AddFusedSurfacePoints(volume, mask, rays, poses[1], 0.9, 0.1, &none);
  EXPECT_TRUE(none.empty());
}

TEST(BuildTreesOptions, CheckNamesTheField) {
  EXPECT_NO_THROW(BuildTreesOptions().Check());
  auto expect_bad = [](auto mutate, const std::string& field) {
    BuildTreesOptions o;
    mutate(&o);
    test::ExpectInvalidArgumentNaming([&] { o.Check(); }, field);
  };
  expect_bad([](BuildTreesOptions* o) { o->trunk_points = "mesh"; },
             "trunk_points");
  expect_bad([](BuildTreesOptions* o) { o->num_fused_frames = 0; },
             "num_fused_frames");
  expect_bad([](BuildTreesOptions* o) { o->angle_weight_m_per_rad = -1; },
             "angle_weight_m_per_rad");
  expect_bad([](BuildTreesOptions* o) { o->tsdf_voxel_m = 0; },
             "tsdf_voxel_m");
  expect_bad([](BuildTreesOptions* o) { o->crop_margin_m = 0; },
             "crop_margin_m");
  expect_bad([](BuildTreesOptions* o) { o->max_depth_m = 0; }, "max_depth_m");
  expect_bad([](BuildTreesOptions* o) { o->measurement_height_m = -0.1; },
             "measurement_height_m");
  expect_bad([](BuildTreesOptions* o) { o->trunk.slice_half_height_m = -1; },
             "slice_half_height_m");
}

}  // namespace
}  // namespace treemorph
