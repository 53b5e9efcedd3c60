#include "semantic/depth_refinement.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <random>
#include <vector>

#include "tests/synthetic_depth.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

using test::AnalyticScene;
using test::CameraAt;

TEST(DepthRefinementOptions, CheckNamesTheBadField) {
  auto expect_bad = [](const DepthRefinementOptions& o, const char* field) {
    test::ExpectInvalidArgumentNaming([&] { o.Check(); }, field);
  };
  DepthRefinementOptions o;
  EXPECT_NO_THROW(o.Check());
  o = {};
  o.num_fused_frames = 0;
  expect_bad(o, "num_fused_frames");
  o = {};
  o.angle_weight_m_per_rad = -1;
  expect_bad(o, "angle_weight_m_per_rad");
  o = {};
  o.consistency_sigmas = 0;
  expect_bad(o, "consistency_sigmas");
  o = {};
  o.min_consistency_threshold_m = -0.1;
  expect_bad(o, "min_consistency_threshold_m");
  o = {};
  o.floating_radius_m = 0;
  expect_bad(o, "floating_radius_m");
  o = {};
  o.floating_min_neighbors = -1;
  expect_bad(o, "floating_min_neighbors");
  o = {};
  o.tsdf.voxel_size_m = -1;
  expect_bad(o, "voxel_size_m");
}

TEST(DepthNoiseModel, StereoAndRelative) {
  DepthNoiseModel m;
  m.stereo_baseline_m = 0.05;
  m.focal_px = 600;
  m.sigma_disparity_px = 0.1;
  // z^2 sigma_d / (f b) = 4 * 0.1 / 30 at 2 m.
  EXPECT_NEAR(m.SigmaZ(2.0), 0.4 / 30.0, 1e-12);
  m.stereo_baseline_m.reset();
  m.relative_sigma = 0.01;
  EXPECT_NEAR(m.SigmaZ(2.0), 0.02, 1e-12);
  DepthRefinementOptions o;
  o.min_consistency_threshold_m = 0.02;
  o.consistency_sigmas = 3;
  EXPECT_NEAR(ConsistencyThreshold(0.5, m, o), 0.02, 1e-12);  // floor
  EXPECT_NEAR(ConsistencyThreshold(2.0, m, o), 0.06, 1e-12);

  Rig rig;
  rig.color = test::TestCamera();
  rig.ir = test::TestCamera();
  rig.ir.params[0] = rig.ir.params[1] = 590;
  rig.has_ir = true;
  rig.stereo_baseline_m = 0.07;
  const DepthNoiseModel from_rig = DepthNoiseModel::FromRig(rig, 0.08);
  EXPECT_EQ(from_rig.focal_px, 590);
  EXPECT_NEAR(from_rig.SigmaZ(1.0), 0.08 / (590 * 0.07), 1e-12);
}

TEST(SelectFusionFrames, ClosestByCentreAndAngle) {
  std::vector<Rigid3d> poses;
  for (int i = 0; i < 8; ++i) {
    poses.push_back(CameraAt(Eigen::Vector3d(0.1 * i, 0, 0)));
  }
  // Frame 4 is also close in position to frame 2 but turned by 90 degrees:
  // with the angle term it is far.
  poses[4] = CameraAt(Eigen::Vector3d(0.21, 0, 0), M_PI / 2);
  const std::vector<size_t> sel = SelectFusionFrames(poses, 2, 4, 0.5);
  ASSERT_EQ(sel.size(), 4u);
  EXPECT_EQ(sel[0], 2u);
  EXPECT_EQ(sel[1], 1u);  // 0.1 m (tie with 3 broken by index)
  EXPECT_EQ(sel[2], 3u);
  EXPECT_EQ(sel[3], 0u);  // 0.2 m < 0.01 + 0.5 * pi / 2 for frame 4
  const std::vector<size_t> no_angle = SelectFusionFrames(poses, 2, 2, 0.0);
  EXPECT_EQ(no_angle[1], 4u);
  EXPECT_EQ(SelectFusionFrames(poses, 0, 100, 0.5).size(), 8u);
  EXPECT_THROW(SelectFusionFrames(poses, 8, 3, 0.5), std::invalid_argument);
  EXPECT_THROW(SelectFusionFrames(poses, 0, 0, 0.5), std::invalid_argument);
}

TEST(RemoveFloatingPixels, RemovesIsolatedPointsOnly) {
  const CameraIntrinsics camera = test::TestCamera(320, 240);
  const CameraRays rays(camera);
  cv::Mat depth(240, 320, CV_32F, cv::Scalar(1.0f));  // plane at 1 m
  // 20 isolated points at 0.5 m (far from the plane and from each other).
  cv::Mat expected_removed(240, 320, CV_8U, cv::Scalar(0));
  for (int i = 0; i < 20; ++i) {
    const int u = 10 + 15 * i, v = 20 + 9 * i;
    depth.at<float>(v, u) = 0.5f;
    expected_removed.at<uint8_t>(v, u) = 1;
  }
  // A pair of adjacent points (each has 1 neighbour < 5): removed.
  depth.at<float>(200, 40) = depth.at<float>(200, 41) = 0.6f;
  expected_removed.at<uint8_t>(200, 40) =
      expected_removed.at<uint8_t>(200, 41) = 1;
  // A 4x4 blob at 0.6 m: every point has >= 8 neighbours within 2 cm: kept.
  depth(cv::Rect(100, 200, 4, 4)).setTo(0.6f);
  const cv::Mat before = depth.clone();
  const size_t removed = RemoveFloatingPixels(rays, 0.02, 5, &depth);
  EXPECT_EQ(removed, 22u);
  for (int v = 0; v < 240; ++v) {
    for (int u = 0; u < 320; ++u) {
      const bool was_removed =
          before.at<float>(v, u) > 0 && depth.at<float>(v, u) == 0;
      ASSERT_EQ(was_removed, expected_removed.at<uint8_t>(v, u) == 1)
          << u << "," << v;
    }
  }
  EXPECT_EQ(RemoveFloatingPixels(rays, 0.02, 0, &depth), 0u);  // disabled
  cv::Mat wrong(10, 10, CV_32F);
  EXPECT_THROW(RemoveFloatingPixels(rays, 0.02, 5, &wrong),
               std::invalid_argument);
}

struct FlyingStats {
  size_t fly = 0, fly_removed = 0, trunk = 0, trunk_removed = 0, bg = 0,
         bg_removed = 0;
  size_t fly_removed_by_floating_alone = 0;
};

// The refinement on a synthetic trunk (vertical cylinder, r = 5 cm, 1 m
// away) in front of a far plane (2.2 m), 12 frames moving along the row,
// stereo noise (sigma_d = 0.05 px: 1.6 mm at the trunk, 8 mm at the plane)
// and mixed pixels on the far side of every trunk silhouette in every frame.
// Ground truth tells which pixels are flying. Refines `target`.
FlyingStats RunFlyingPixelScene(int target, float fixed_alpha,
                                DepthRefinementReport* report) {
  const CameraIntrinsics camera = test::TestCamera();
  AnalyticScene scene;
  scene.planes.push_back(
      {Eigen::Vector3d(0, 0, 2.2), Eigen::Vector3d(0, 0, -1)});
  scene.cylinders.push_back(
      {Eigen::Vector3d(0.0, 0, 1.0), Eigen::Vector3d::UnitY(), 0.05});
  const int kCylinderId = 1;
  const int n = 12;
  std::vector<Rigid3d> poses;
  for (int i = 0; i < n; ++i) {
    poses.push_back(CameraAt(Eigen::Vector3d(-0.15 + 0.025 * i, 0, 0)));
  }
  DepthNoiseModel noise;
  noise.stereo_baseline_m = 0.05;
  noise.focal_px = camera.FocalX();
  noise.sigma_disparity_px = 0.05;
  std::mt19937 rng(11);
  std::vector<cv::Mat> depths(n), ids(n), flying(n);
  for (int i = 0; i < n; ++i) {
    scene.Render(camera, poses[i], &depths[i], &ids[i]);
    flying[i] = test::AddFlyingPixels(0.3, &rng, &depths[i], fixed_alpha);
    for (int v = 0; v < depths[i].rows; ++v) {
      for (int u = 0; u < depths[i].cols; ++u) {
        float& z = depths[i].at<float>(v, u);
        std::normal_distribution<float> g(0.0f,
                                          static_cast<float>(noise.SigmaZ(z)));
        z += g(rng);
      }
    }
  }
  DepthRefinementOptions options;
  DepthSequenceRefiner refiner(camera, noise, options, poses,
                               [&](size_t i) { return depths[i].clone(); });
  const cv::Mat refined = refiner.RefineFrame(target, report);
  cv::Mat floating_only = depths[target].clone();
  RemoveFloatingPixels(refiner.rays(), options.floating_radius_m,
                       options.floating_min_neighbors, &floating_only);
  FlyingStats s;
  for (int v = 0; v < refined.rows; ++v) {
    for (int u = 0; u < refined.cols; ++u) {
      const bool removed = refined.at<float>(v, u) == 0;
      if (flying[target].at<uint8_t>(v, u)) {
        ++s.fly;
        s.fly_removed += removed;
        s.fly_removed_by_floating_alone += floating_only.at<float>(v, u) == 0;
      } else if (ids[target].at<int>(v, u) == kCylinderId) {
        ++s.trunk;
        s.trunk_removed += removed;
      } else {
        ++s.bg;
        s.bg_removed += removed;
      }
    }
  }
  std::printf(
      "frame %d (alpha %s): flying %zu removed %zu (%.1f%%, floating filter "
      "alone %zu); trunk %zu removed %zu (%.2f%%); background %zu removed "
      "%zu (%.2f%%)\n"
      "  filters: inconsistent %zu, no surface %zu, floating %zu, unchecked "
      "%zu; fusion %.2f s, filters %.2f s (wall)\n",
      target, fixed_alpha > 0 ? "fixed" : "random", s.fly, s.fly_removed,
      100.0 * s.fly_removed / s.fly, s.fly_removed_by_floating_alone, s.trunk,
      s.trunk_removed, 100.0 * s.trunk_removed / s.trunk, s.bg, s.bg_removed,
      100.0 * s.bg_removed / s.bg, report->num_removed_inconsistent,
      report->num_removed_no_surface, report->num_removed_floating,
      report->num_unchecked_range, report->fusion_seconds,
      report->filter_seconds);
  return s;
}

TEST(DepthRefinement, RemovesFlyingPixelsAtTrunkEdges) {
  for (const int target : {5, 0}) {  // middle and end of the sequence
    DepthRefinementReport report;
    const FlyingStats s = RunFlyingPixelScene(target, -1.0f, &report);
    EXPECT_GT(s.fly, 500u);
    EXPECT_GT(s.fly_removed, 0.9 * s.fly);
    EXPECT_LT(s.trunk_removed, 0.05 * s.trunk);
    EXPECT_LT(s.bg_removed, 0.05 * s.bg);
    EXPECT_EQ(report.num_fused_frames, 10);
    EXPECT_EQ(report.num_valid_input - report.num_removed(),
              report.num_valid_output);
  }
}

// A coherent band of mixed pixels (one alpha along the whole silhouette):
// each flying pixel has neighbours along the edge, so the floating filter
// alone keeps most of them; the fusion removes them.
TEST(DepthRefinement, FusionRemovesCoherentMixedPixelsTheFloatingFilterKeeps) {
  DepthRefinementReport report;
  const FlyingStats s = RunFlyingPixelScene(5, 0.5f, &report);
  EXPECT_GT(s.fly, 500u);
  EXPECT_LT(s.fly_removed_by_floating_alone, 0.5 * s.fly);
  EXPECT_GT(s.fly_removed, 0.9 * s.fly);
  EXPECT_LT(s.trunk_removed, 0.05 * s.trunk);
  EXPECT_GT(report.num_removed_inconsistent + report.num_removed_no_surface,
            0.9 * s.fly);
}

}  // namespace
}  // namespace treemorph
