#include "recording/depth_registration.h"

#include <gtest/gtest.h>

#include "recording/synthetic_bag.h"

namespace treemorph::recording {
namespace {

struct Agreement {
  int compared = 0;     // registered pixels with a reference around them
  int outside = 0;      // registered value outside the reference's 3x3 range +- 1 unit
  int reference = 0;    // reference pixels with a full 3x3 valid neighbourhood
  int covered = 0;      // of those, registered
};

// Registered depth A against the depth rendered straight from the colour
// camera G: A(p) must lie within [min - 1, max + 1] of G over p's 3x3
// neighbourhood (the depth of a point within 1 px, up to 1 unit of
// quantisation).
Agreement Compare(const cv::Mat& a, const cv::Mat& g) {
  Agreement r;
  for (int y = 1; y + 1 < g.rows; ++y) {
    for (int x = 1; x + 1 < g.cols; ++x) {
      int lo = 1 << 30, hi = -1;
      bool full = true;
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const int v = g.at<uint16_t>(y + dy, x + dx);
          if (v == 0) {
            full = false;
            continue;
          }
          lo = std::min(lo, v);
          hi = std::max(hi, v);
        }
      }
      const int av = a.at<uint16_t>(y, x);
      if (full) {
        ++r.reference;
        if (av > 0) ++r.covered;
      }
      if (av == 0 || hi < 0) continue;
      ++r.compared;
      if (av < lo - 1 || av > hi + 1) ++r.outside;
    }
  }
  return r;
}

void ExpectAgreement(const CameraIntrinsics& color, const CameraIntrinsics& depth,
                     const Rigid3d& depth_from_color, double min_coverage) {
  const double scale = 0.001;
  const Rigid3d world_from_color(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.4, 0, 0));
  const cv::Mat d = RenderDepth(depth, world_from_color * depth_from_color.Inverse(), scale);
  const cv::Mat g = RenderDepth(color, world_from_color, scale);
  const DepthRegistration reg(depth, color, depth_from_color.Inverse(), scale);
  const cv::Mat a = reg.Register(d);
  ASSERT_EQ(a.size(), g.size());
  const Agreement r = Compare(a, g);
  EXPECT_GT(r.compared, 0.9 * color.width * color.height);
  EXPECT_EQ(r.outside, 0) << "of " << r.compared;
  // Holes only where the depth camera does not see what the colour camera
  // sees (beside the trunks): a few per cent.
  EXPECT_GE(r.covered, min_coverage * r.reference) << r.covered << " of " << r.reference;
}

TEST(DepthRegistration, AgreesWithDepthRenderedFromTheColourCamera) {
  ExpectAgreement(SyntheticBagOptions::DefaultColor(), SyntheticBagOptions::DefaultDepth(),
                  SyntheticBagOptions::DefaultDepthFromColor(), 0.97);
}

TEST(DepthRegistration, CoarseDepthIntoFinerDistortedColourHasNoPinholes) {
  // Depth 320x240 (f 192) into colour 640x480 with Brown-Conrady distortion.
  CameraIntrinsics color;
  color.model = CameraModelId::kOpenCv;
  color.width = 640;
  color.height = 480;
  color.params = {610, 612, 322.5, 236.0, 0.08, -0.12, 0.001, -0.0015};
  CameraIntrinsics depth;
  depth.model = CameraModelId::kPinhole;
  depth.width = 320;
  depth.height = 240;
  depth.params = {192.0, 192.0, 160.1, 119.4};
  ExpectAgreement(color, depth, SyntheticBagOptions::DefaultDepthFromColor(), 0.97);
  // Centre-only splatting leaves about 3 of 4 colour pixels empty.
  const cv::Mat d = RenderDepth(depth, SyntheticBagOptions::DefaultDepthFromColor().Inverse(), 0.001);
  DepthRegistrationOptions centre_only;
  centre_only.splat_footprint = false;
  const cv::Mat a = DepthRegistration(depth, color, SyntheticBagOptions::DefaultDepthFromColor().Inverse(),
                                      0.001, centre_only)
                        .Register(d);
  EXPECT_LT(cv::countNonZero(a), 0.5 * a.total());
}

TEST(DepthRegistration, IdentityIsExact) {
  const CameraIntrinsics c = SyntheticBagOptions::DefaultColor();
  const cv::Mat d = RenderDepth(c, Rigid3d(), 0.001);
  const cv::Mat a = DepthRegistration(c, c, Rigid3d(), 0.001).Register(d);
  EXPECT_EQ(cv::countNonZero(a != d), 0);
}

TEST(DepthRegistration, NearestWinsWhereTwoPixelsLand) {
  // With a 0.5 m baseline a near point (0.5 m) and a far one (5 m) seen by
  // different depth pixels project onto the same colour pixel; the near one
  // must win.
  CameraIntrinsics c;
  c.model = CameraModelId::kPinhole;
  c.width = 41;
  c.height = 1;
  c.params = {10, 10, 20, 0};
  const Rigid3d color_from_depth(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-0.5, 0, 0));
  cv::Mat d(1, 41, CV_16UC1, cv::Scalar(0));
  // colour pixel uc: x_c / z = (uc - 20) / 10 -> x_d = x_c + 0.5.
  // uc = 18: far z = 5: x_c = -1, x_d = -0.5 -> u_d = 20 - 1 = 19.
  //          near z = 0.5: x_c = -0.1, x_d = 0.4 -> u_d = 20 + 8 = 28.
  d.at<uint16_t>(0, 19) = 5000;
  d.at<uint16_t>(0, 28) = 500;
  DepthRegistrationOptions centre_only;
  centre_only.splat_footprint = false;
  const cv::Mat a = DepthRegistration(c, c, color_from_depth, 0.001, centre_only).Register(d);
  EXPECT_EQ(a.at<uint16_t>(0, 18), 500);
}

}  // namespace
}  // namespace treemorph::recording
