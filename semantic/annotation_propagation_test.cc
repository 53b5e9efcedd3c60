#include "semantic/annotation_propagation.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "tests/synthetic_depth.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

using test::AnalyticScene;
using test::CameraAt;

struct Sequence {
  CameraIntrinsics camera = test::TestCamera();
  AnalyticScene scene;
  std::vector<Rigid3d> poses;
  std::vector<cv::Mat> depths, ids;
};

// A trunk (r = 5 cm, axis = world y) 1 m in front of the cameras, a plane
// 2.5 m away, six cameras moving 2 cm apart along x.
Sequence MakeSequence() {
  Sequence s;
  s.scene.planes.push_back(
      {Eigen::Vector3d(0, 0, 2.5), Eigen::Vector3d(0, 0, -1)});
  s.scene.cylinders.push_back(
      {Eigen::Vector3d(0, 0, 1.0), Eigen::Vector3d::UnitY(), 0.05});
  for (int i = 0; i < 6; ++i) {
    s.poses.push_back(CameraAt(Eigen::Vector3d(-0.1 + 0.02 * i, 0, 0)));
    cv::Mat d, id;
    s.scene.Render(s.camera, s.poses.back(), &d, &id);
    s.depths.push_back(d);
    s.ids.push_back(id);
  }
  return s;
}

// Trunk band polygon of frame 0: the trunk centre is at u = cx + f * 0.1.
std::vector<Eigen::Vector2d> AnnotatedPolygon(const Sequence& s) {
  const double uc = s.camera.PrincipalX() + s.camera.FocalX() * 0.1;
  return {{uc - 24, 200}, {uc + 24, 200}, {uc + 24, 280}, {uc - 24, 280}};
}

TEST(PropagationOptions, CheckNamesTheBadField) {
  PropagationOptions o;
  EXPECT_NO_THROW(o.Check());
  o.max_off_trunk_fraction = 1.5;
  test::ExpectInvalidArgumentNaming([&] { o.Check(); },
                                    "max_off_trunk_fraction");
  o = {};
  o.min_trunk_points = 2;
  EXPECT_THROW(o.Check(), std::invalid_argument);
  o = {};
  o.point_stride = 0;
  EXPECT_THROW(o.Check(), std::invalid_argument);
}

TEST(AnnotationPropagation, ProposalContainsTheProjectedTrunk) {
  const Sequence s = MakeSequence();
  const PropagationOptions options;
  const std::vector<Eigen::Vector3d> points = TrunkPointsFromPolygon(
      s.camera, s.poses[0], s.depths[0], AnnotatedPolygon(s), options);
  ASSERT_GT(points.size(), 3000u);
  // Every trunk point lies on the cylinder.
  for (const Eigen::Vector3d& x : points) {
    ASSERT_NEAR(std::hypot(x.x(), x.z() - 1.0), 0.05, 1e-3);
  }
  for (int j = 1; j < 6; ++j) {
    TrunkProposal p;
    ASSERT_TRUE(ProposeTrunkRegion(s.camera, s.poses[j], s.depths[j], points,
                                   "T-01", options, &p));
    EXPECT_FALSE(p.flagged) << "frame " << j << ": " << p.reason;
    EXPECT_EQ(p.reason, "ok");
    EXPECT_NEAR(p.projected_depth_m, p.median_depth_m, 0.02);
    // The polygon contains every projected trunk point.
    std::vector<cv::Point2f> poly;
    for (const auto& q : p.polygon) poly.emplace_back(q.x(), q.y());
    const Rigid3d cam_from_world = s.poses[j].Inverse();
    for (const Eigen::Vector3d& x : points) {
      Eigen::Vector2d uv;
      ASSERT_TRUE(s.camera.ImageFromCamera(cam_from_world * x, &uv));
      ASSERT_GE(cv::pointPolygonTest(poly, cv::Point2f(uv.x(), uv.y()), true),
                -1e-2);
    }
    // ... and its depth pixels are on the trunk (ground-truth ids).
    const cv::Mat mask = PolygonMask(p.polygon, s.depths[j].size());
    int inside = 0, on_cylinder = 0;
    for (int v = 0; v < mask.rows; ++v) {
      for (int u = 0; u < mask.cols; ++u) {
        if (!mask.at<uint8_t>(v, u)) continue;
        ++inside;
        on_cylinder += s.ids[j].at<int>(v, u) == 1;
      }
    }
    EXPECT_GT(on_cylinder, 0.95 * inside) << "frame " << j;
    EXPECT_EQ(inside, p.num_pixels);
  }
}

TEST(AnnotationPropagation, ProposalOnBackgroundIsFlagged) {
  const Sequence s = MakeSequence();
  const PropagationOptions options;
  const std::vector<Eigen::Vector3d> points = TrunkPointsFromPolygon(
      s.camera, s.poses[0], s.depths[0], AnnotatedPolygon(s), options);
  // A pose error of 15 cm: the projected region falls beside the trunk,
  // on the background plane.
  Rigid3d wrong = s.poses[3];
  wrong.translation.x() += 0.15;
  TrunkProposal p;
  ASSERT_TRUE(ProposeTrunkRegion(s.camera, wrong, s.depths[3], points, "T-01",
                                 options, &p));
  EXPECT_TRUE(p.flagged);
  EXPECT_EQ(p.reason, "median_offset");
  EXPECT_NEAR(p.median_depth_m, 2.5, 0.01);
  EXPECT_GT(p.off_trunk_fraction, 0.9);

  // Half on the trunk, half on the background: the median may stay on
  // either, the share of pixels off the trunk flags it.
  Rigid3d half = s.poses[3];
  half.translation.x() += 0.04;
  ASSERT_TRUE(ProposeTrunkRegion(s.camera, half, s.depths[3], points, "T-01",
                                 options, &p));
  EXPECT_TRUE(p.flagged) << p.off_trunk_fraction;

  // A frame without depth in the region.
  cv::Mat empty(s.depths[3].size(), CV_32F, cv::Scalar(0));
  ASSERT_TRUE(ProposeTrunkRegion(s.camera, s.poses[3], empty, points, "T-01",
                                 options, &p));
  EXPECT_TRUE(p.flagged);
  EXPECT_EQ(p.reason, "no_depth");

  // Looking away: no proposal.
  const Rigid3d away = CameraAt(Eigen::Vector3d(0, 0, 0), M_PI);
  EXPECT_FALSE(ProposeTrunkRegion(s.camera, away, s.depths[3], points, "T-01",
                                  options, &p));
}

TEST(AnnotationPropagation, ClipAndMask) {
  const std::vector<Eigen::Vector2d> square = {
      {-20, -20}, {30, -20}, {30, 30}, {-20, 30}};
  const auto clipped = ClipPolygonToImage(square, 100, 80);
  ASSERT_GE(clipped.size(), 4u);
  for (const auto& p : clipped) {
    EXPECT_TRUE(IsInsideImage(p, 100, 80)) << p.transpose();
  }
  // Pixels 0..30 in x and y have their centre inside [-0.5, 30]^2.
  const cv::Mat mask = PolygonMask(clipped, cv::Size(100, 80));
  const int n = cv::countNonZero(mask);
  EXPECT_GE(n, 30 * 30);
  EXPECT_LE(n, 32 * 32);
  EXPECT_TRUE(ClipPolygonToImage({{200, 200}, {300, 200}, {300, 300}}, 100, 80)
                  .empty());
}

TEST(AnnotationPropagation, ProposalShapeRoundTripsAsLabelMeProposal) {
  TrunkProposal p;
  p.tree_id = "T-03";
  p.polygon = {{10, 10}, {50, 10}, {50, 90}};
  p.flagged = true;
  p.reason = "off_trunk";
  LabelMeFile file;
  file.image_path = "000001.png";
  file.image_width = 640;
  file.image_height = 480;
  file.shapes.push_back(ProposalShape(p));
  const LabelMeFile back = ParseLabelMe(LabelMeToJson(file), "x.json");
  ASSERT_EQ(back.shapes.size(), 1u);
  EXPECT_TRUE(back.shapes[0].is_proposal);
  EXPECT_EQ(back.shapes[0].kind, AnnotationKind::kTrunk);
  EXPECT_EQ(back.shapes[0].tree_id, "T-03");
  EXPECT_EQ(back.shapes[0].points.size(), 3u);
}

TEST(AnnotationPropagation, OverlayMarksTheRegion) {
  const Sequence s = MakeSequence();
  const PropagationOptions options;
  const auto points = TrunkPointsFromPolygon(s.camera, s.poses[0], s.depths[0],
                                             AnnotatedPolygon(s), options);
  TrunkProposal p;
  ASSERT_TRUE(ProposeTrunkRegion(s.camera, s.poses[2], s.depths[2], points,
                                 "T-01", options, &p));
  const cv::Mat color(480, 640, CV_8UC3, cv::Scalar(0, 0, 0));
  const cv::Mat overlay = DrawProposalOverlay(color, s.depths[2], {p}, options);
  ASSERT_EQ(overlay.size(), color.size());
  // Centre of the polygon: tinted green (on the trunk).
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  for (const auto& q : p.polygon) c += q;
  c /= p.polygon.size();
  const cv::Vec3b px =
      overlay.at<cv::Vec3b>(static_cast<int>(c.y()), static_cast<int>(c.x()));
  EXPECT_EQ(px, cv::Vec3b(0, 127, 0));
}

}  // namespace
}  // namespace treemorph
