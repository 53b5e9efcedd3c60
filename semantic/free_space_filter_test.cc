#include "semantic/free_space_filter.h"

#include <gtest/gtest.h>

#include <vector>

#include "tests/synthetic_depth.h"

namespace treemorph {
namespace {

using test::AnalyticScene;
using test::CameraAt;
using test::TestCamera;

// A wall 2 m away (normal towards the cameras) and a ball in front of it;
// five cameras at z = 0 looking along +z, spread 0.6 m along x.
struct WallAndBall {
  AnalyticScene scene;
  CameraIntrinsics camera = TestCamera(320, 240);
  std::vector<Rigid3d> world_from_camera;
  WallAndBall() {
    scene.planes.push_back(
        {Eigen::Vector3d(0, 0, 2.0), Eigen::Vector3d(0, 0, -1)});
    scene.spheres.push_back({Eigen::Vector3d(0, 0, 1.3), 0.15});
    for (int i = 0; i < 5; ++i) {
      world_from_camera.push_back(
          CameraAt(Eigen::Vector3d(-0.3 + 0.15 * i, 0, 0)));
    }
  }
  // Runs the filter over every camera; `blank` clears a pixel box of
  // every depth map (no measurement there).
  FreeSpaceFilter Run(const std::vector<Eigen::Vector3d>& points,
                      const FreeSpaceFilterOptions& options,
                      const cv::Rect& blank = cv::Rect()) const {
    FreeSpaceFilter filter(points, options);
    const CameraRays rays(camera);
    for (const Rigid3d& pose : world_from_camera) {
      cv::Mat depth;
      scene.Render(camera, pose, &depth);
      if (blank.area() > 0) depth(blank).setTo(0.0f);
      filter.AddView(rays, pose.Inverse(), depth);
    }
    return filter;
  }
};

TEST(FreeSpaceFilter, RemovesPointsTheCamerasSeeThroughAndKeepsSurfaces) {
  const WallAndBall s;
  const std::vector<Eigen::Vector3d> points = {
      Eigen::Vector3d(0.5, 0.2, 2.0),    // 0: on the wall, seen by all
      Eigen::Vector3d(0.5, 0.2, 1.85),   // 1: 15 cm in front of the wall
      Eigen::Vector3d(0.5, 0.2, 1.975),  // 2: within the margin: support
      Eigen::Vector3d(0.0, 0.0, 1.15),   // 3: the ball's front pole
      Eigen::Vector3d(0.0, 0.0, 1.6),    // 4: behind the ball (hidden)
      Eigen::Vector3d(0.0, 0.0, 2.3),    // 5: behind the wall
      Eigen::Vector3d(0.0, 0.15, 1.3),   // 6: the ball's rim (silhouette)
      Eigen::Vector3d(-0.4, -0.1, 1.0),  // 7: floating in front of the wall
  };
  FreeSpaceFilterOptions options;
  const FreeSpaceFilter filter = s.Run(points, options);
  const std::vector<bool> keep = filter.Keep();
  const std::vector<uint16_t> violations = filter.violations();
  const std::vector<uint16_t> support = filter.support();
  EXPECT_EQ(filter.num_views(), 5);
  EXPECT_TRUE(keep[0]);
  EXPECT_EQ(support[0], 5);
  EXPECT_EQ(violations[0], 0);
  EXPECT_FALSE(keep[1]);
  EXPECT_EQ(violations[1], 5);
  EXPECT_TRUE(keep[2]);
  EXPECT_EQ(support[2], 5);
  EXPECT_TRUE(keep[3]);
  EXPECT_GE(support[3], 4);
  EXPECT_TRUE(keep[4]);  // unknown space is not free space
  EXPECT_EQ(violations[4], 0);
  EXPECT_TRUE(keep[5]);
  EXPECT_EQ(violations[5], 0);
  EXPECT_TRUE(keep[6]);  // the window holds the ball itself
  EXPECT_EQ(violations[6], 0);
  EXPECT_FALSE(keep[7]);
}

TEST(FreeSpaceFilter, UnmeasuredPixelsAreNoEvidence) {
  const WallAndBall s;
  // Point 1 of the test above, with its pixels blanked in every view
  // (a hole in the depth maps: dropout, sky).
  const std::vector<Eigen::Vector3d> points = {
      Eigen::Vector3d(0.5, 0.2, 1.85)};
  FreeSpaceFilterOptions options;
  const FreeSpaceFilter filter =
      s.Run(points, options, cv::Rect(0, 0, 320, 240));
  EXPECT_TRUE(filter.Keep()[0]);
  EXPECT_EQ(filter.violations()[0], 0);
  EXPECT_EQ(filter.support()[0], 0);
}

TEST(FreeSpaceFilter, NeedsMinViolationsAndMoreViolationsThanSupport) {
  const WallAndBall s;
  const std::vector<Eigen::Vector3d> points = {
      Eigen::Vector3d(0.5, 0.2, 1.85)};
  FreeSpaceFilterOptions options;
  options.min_violations = 6;  // five views only
  EXPECT_TRUE(s.Run(points, options).Keep()[0]);
  options.min_violations = 5;
  EXPECT_FALSE(s.Run(points, options).Keep()[0]);
  // A point supported as often as violated stays (ratio 1).
  FreeSpaceFilter filter(points, FreeSpaceFilterOptions());
  const CameraRays rays(s.camera);
  for (int i = 0; i < 2; ++i) {
    cv::Mat depth;
    s.scene.Render(s.camera, s.world_from_camera[i], &depth);
    filter.AddView(rays, s.world_from_camera[i].Inverse(), depth);
    // The same pose measuring the point itself.
    cv::Mat own(depth.size(), CV_32F, cv::Scalar(1.85f));
    filter.AddView(rays, s.world_from_camera[i].Inverse(), own);
  }
  EXPECT_EQ(filter.violations()[0], 2);
  EXPECT_EQ(filter.support()[0], 2);
  EXPECT_TRUE(filter.Keep()[0]);
}

TEST(FreeSpaceFilter, PointsOutsideEveryFrustumAreUntouched) {
  const WallAndBall s;
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 200; ++i) {  // a 20 m line of floating points
    points.emplace_back(-10.0 + 0.1 * i, 0.2, 1.85);
  }
  const FreeSpaceFilter filter = s.Run(points, FreeSpaceFilterOptions());
  const std::vector<bool> keep = filter.Keep();
  const std::vector<uint16_t> v = filter.violations();
  int removed = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    if (std::abs(points[i].x()) > 4.0) EXPECT_EQ(v[i], 0) << i;
    removed += !keep[i];
  }
  // The part in front of the wall that every camera sees: |x| < ~0.6 m.
  EXPECT_GE(removed, 10);
}

TEST(FreeSpaceFilter, OptionsCheck) {
  FreeSpaceFilterOptions o;
  o.margin_m = 0;
  EXPECT_THROW(o.Check(), std::invalid_argument);
  o = FreeSpaceFilterOptions();
  o.min_violations = 0;
  EXPECT_THROW(o.Check(), std::invalid_argument);
  o = FreeSpaceFilterOptions();
  o.max_depth_m = o.min_depth_m;
  EXPECT_THROW(o.Check(), std::invalid_argument);
}

}  // namespace
}  // namespace treemorph
