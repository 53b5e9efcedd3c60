#include "semantic/trunk_edges.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>
#include "tests/test_support.h"

namespace treemorph {
namespace {

TEST(TrunkEdgesTest, TotalLeastSquaresExactAndOrthogonal) {
  // A steep line x = 100 + 0.1 y: ordinary least squares y(x) would be
  // ill-posed, TLS is exact.
  std::vector<Eigen::Vector2d> pts;
  for (int y = 0; y < 50; ++y) pts.emplace_back(100 + 0.1 * y, y);
  double rms = -1;
  const Eigen::Vector3d l = FitLineTotalLeastSquares(pts, &rms);
  EXPECT_NEAR(std::hypot(l(0), l(1)), 1.0, 1e-12);
  for (const auto& p : pts)
    EXPECT_NEAR(l(0) * p.x() + l(1) * p.y() + l(2), 0, 1e-9);
  EXPECT_NEAR(rms, 0.0, 1e-9);
  // Symmetric orthogonal offsets of +-1: the line stays, rms = 1.
  std::vector<Eigen::Vector2d> two;
  for (int y = 0; y < 20; ++y) {
    two.emplace_back(10 + (y % 2 ? 1 : -1), y);
  }
  const Eigen::Vector3d l2 = FitLineTotalLeastSquares(two, &rms);
  // At the centre row (the alternation tilts the line slightly).
  EXPECT_NEAR(-(l2(1) * 9.5 + l2(2)) / l2(0), 10.0, 0.06);
  EXPECT_NEAR(rms, 1.0, 0.05);
  EXPECT_THROW(FitLineTotalLeastSquares({Eigen::Vector2d(1, 1)}),
               std::invalid_argument);
}

// A trunk-like band: a slanted quadrilateral filled with sub-pixel
// anti-aliased edges on a textured background, Gaussian noise sigma = 4
// grey levels. The polygon is the band between rows 100 and 380, 3 px wider
// than the trunk (annotation slack). The recovered lines must lie within
// 0.5 px of the true edges at both ends (edge noise / sqrt(rows) is far
// smaller; 0.5 px allows the Canny/parabola discretisation bias).
TEST(TrunkEdgesTest, DetectsBoundaryLinesOnSyntheticImage) {
  const int w = 640, h = 480;
  std::mt19937 rng(2);
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(60, 140, 80));
  // Background texture: random dark blobs (leaves).
  std::uniform_int_distribution<int> ux(0, w - 1), uy(0, h - 1), ur(2, 8);
  for (int i = 0; i < 300; ++i) {
    cv::circle(img, cv::Point(ux(rng), uy(rng)), ur(rng),
               cv::Scalar(40, 110, 60), cv::FILLED);
  }
  // True edges: x = x0 + slope * y. Drawn with cv::fillPoly at 8x the
  // resolution and averaged down (INTER_AREA), which anti-aliases the edges
  // with a known geometry: high-res coordinate X = 8 (x + 0.5) - 0.5.
  const double l0 = 250.3, ls = 0.06, r0 = 342.7, rs = 0.08;
  constexpr int kScale = 8, kShift = 4;
  auto fp = [&](double x, double y) {
    const double X = kScale * (x + 0.5) - 0.5, Y = kScale * (y + 0.5) - 0.5;
    return cv::Point(static_cast<int>(std::lround(X * (1 << kShift))),
                     static_cast<int>(std::lround(Y * (1 << kShift))));
  };
  cv::Mat big;
  cv::resize(img, big, cv::Size(w * kScale, h * kScale), 0, 0,
             cv::INTER_NEAREST);
  std::vector<cv::Point> trunk = {fp(l0 - 20 * ls, -20), fp(r0 - 20 * rs, -20),
                                  fp(r0 + 500 * rs, 500),
                                  fp(l0 + 500 * ls, 500)};
  cv::fillPoly(big, std::vector<std::vector<cv::Point>>{trunk},
               cv::Scalar(70, 80, 110), cv::LINE_8, kShift);
  cv::resize(big, img, cv::Size(w, h), 0, 0, cv::INTER_AREA);
  cv::Mat noise(h, w, CV_16SC3);
  cv::randn(noise, 0, 4);
  cv::Mat img16;
  img.convertTo(img16, CV_16SC3);
  img16 += noise;
  img16.convertTo(img, CV_8UC3);

  std::vector<Eigen::Vector2d> polygon = {{l0 + 100 * ls - 3, 100},
                                          {r0 + 100 * rs + 3, 100},
                                          {r0 + 380 * rs + 3, 380},
                                          {l0 + 380 * ls - 3, 380}};
  const TrunkBoundaryLines lines =
      DetectTrunkBoundaryLines(img, polygon, TrunkEdgeOptions());
  ASSERT_TRUE(lines.found());
  auto x_at = [](const Eigen::Vector3d& l, double y) {
    return -(l(1) * y + l(2)) / l(0);
  };
  for (double y : {110.0, 370.0}) {
    EXPECT_NEAR(x_at(lines.left.line, y), l0 + ls * y, 0.5) << y;
    EXPECT_NEAR(x_at(lines.right.line, y), r0 + rs * y, 0.5) << y;
  }
  EXPECT_GT(lines.left.num_rows, 200);
  EXPECT_LT(lines.left.rms_px, 0.6);
  EXPECT_LT(lines.left.top.y(), lines.left.bottom.y());
}

TEST(TrunkEdgesTest, UniformImageHasNoEdges) {
  cv::Mat img(200, 200, CV_8UC3, cv::Scalar(100, 100, 100));
  const TrunkBoundaryLines lines = DetectTrunkBoundaryLines(
      img, {{50, 50}, {150, 50}, {150, 150}, {50, 150}}, TrunkEdgeOptions());
  EXPECT_FALSE(lines.left.found);
  EXPECT_FALSE(lines.right.found);
  EXPECT_FALSE(lines.found());
}

TEST(TrunkEdgesTest, PolygonMaskUsesPixelCentres) {
  // Square with corners at pixel centres 10..19: 10 x 10 pixels (boundary
  // pixels count as inside for fillPoly).
  const cv::Mat m = TrunkPolygonMask({{10, 10}, {19, 10}, {19, 19}, {10, 19}},
                                     cv::Size(40, 40));
  EXPECT_EQ(cv::countNonZero(m), 100);
  EXPECT_EQ(m.at<uint8_t>(10, 10), 255);
  EXPECT_EQ(m.at<uint8_t>(9, 10), 0);
  EXPECT_EQ(
      cv::countNonZero(TrunkPolygonMask({{1, 1}, {2, 2}}, cv::Size(5, 5))), 0);
}

TEST(TrunkEdgesTest, RejectsBadInputAndOptions) {
  cv::Mat img(50, 50, CV_8UC3, cv::Scalar(0, 0, 0));
  EXPECT_THROW(DetectTrunkBoundaryLines(cv::Mat(), {{1, 1}, {2, 1}, {2, 2}},
                                        TrunkEdgeOptions()),
               std::invalid_argument);
  EXPECT_THROW(
      DetectTrunkBoundaryLines(img, {{1, 1}, {2, 1}}, TrunkEdgeOptions()),
      std::invalid_argument);
  auto expect_field = [](TrunkEdgeOptions o, const std::string& field) {
    test::ExpectInvalidArgumentNaming([&] { o.Check(); }, field);
  };
  TrunkEdgeOptions o;
  o.search_px = 0;
  expect_field(o, "search_px");
  o = {};
  o.canny_high = 1;
  o.canny_low = 5;
  expect_field(o, "canny_high");
  o = {};
  o.min_row_fraction = 0;
  expect_field(o, "min_row_fraction");
  o = {};
  o.max_gradient_angle_deg = 100;
  expect_field(o, "max_gradient_angle_deg");
  o = {};
  o.line_inlier_px = 0;
  expect_field(o, "line_inlier_px");
}

}  // namespace
}  // namespace treemorph
