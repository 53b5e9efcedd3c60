#include "recording/depth_registration.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "recording/synthetic_bag.h"

namespace treemorph::recording {
namespace {

struct Agreement {
  int compared = 0;   // registered pixels where the depth camera sees G's point
  int outside = 0;    // of those, outside G's range around the pixel +- 1 unit
  int reference = 0;  // pixels whose G point the depth camera sees
  int covered = 0;    // of those, registered
  int shadow = 0;     // pixels whose G point the depth camera does not see
};

// Registered depth A against the depth G rendered straight from the colour
// camera. Known answer: where the depth camera sees the point that the
// colour camera sees at pixel p, A(p) lies within [min - 1, max + 1] of G
// over the pixels within one depth pixel of p (radius r colour pixels,
// r = ceil(f_color / f_depth)), i.e. the depth of a point within 1 (depth)
// pixel, up to 1 unit: the input's quantisation (0.5 unit, scaled by about
// 1 into the colour frame), the output's rounding (0.5) and the reference's
// (0.5) add to at most 1.5 units, 1 in integers. Where the depth camera
// does not see G's point (the occlusion shadow beside a trunk, a 15 mm
// baseline away) the contract allows a hole, and what shows through from
// behind is not compared.
Agreement Compare(const cv::Mat& a, const cv::Mat& g, const cv::Mat& d,
                  const CameraIntrinsics& color, const CameraIntrinsics& depth,
                  const Rigid3d& depth_from_color, double scale) {
  Agreement r;
  const int rad =
      static_cast<int>(std::ceil(color.FocalX() / depth.FocalX() - 1e-9));
  for (int y = rad; y + rad < g.rows; ++y) {
    for (int x = rad; x + rad < g.cols; ++x) {
      const int gv = g.at<uint16_t>(y, x);
      if (gv == 0) continue;
      // Does the depth camera see G's point?
      const Eigen::Vector2d n = color.CameraFromImage(Eigen::Vector2d(x, y));
      const Eigen::Vector3d xc(n.x() * gv * scale, n.y() * gv * scale,
                               gv * scale);
      Eigen::Vector2d q;
      const Eigen::Vector3d xd = depth_from_color * xc;
      bool seen = false;
      if (depth.ImageFromCamera(xd, &q)) {
        const int qu = static_cast<int>(std::lround(q.x())),
                  qv = static_cast<int>(std::lround(q.y()));
        // The point's depth within the range of the 3x3 depth pixels
        // around q (+- 1 cm): the depth camera sees it, not something nearer.
        double lo = 1e9, hi = -1;
        for (int dv = -1; dv <= 1; ++dv)
          for (int du = -1; du <= 1; ++du) {
            const int uu = qu + du, vv = qv + dv;
            if (uu < 0 || vv < 0 || uu >= d.cols || vv >= d.rows) continue;
            const int dz = d.at<uint16_t>(vv, uu);
            if (dz == 0) continue;
            lo = std::min(lo, dz * scale);
            hi = std::max(hi, dz * scale);
          }
        seen = hi > 0 && xd.z() > lo - 0.01 && xd.z() < hi + 0.01;
      }
      if (!seen) {
        ++r.shadow;
        continue;
      }
      ++r.reference;
      const int av = a.at<uint16_t>(y, x);
      if (av == 0) continue;
      ++r.covered;
      int lo = 1 << 30, hi = -1;
      for (int dy = -rad; dy <= rad; ++dy)
        for (int dx = -rad; dx <= rad; ++dx) {
          const int v = g.at<uint16_t>(y + dy, x + dx);
          if (v) lo = std::min(lo, v), hi = std::max(hi, v);
        }
      ++r.compared;
      if (av < lo - 1 || av > hi + 1) {
        ++r.outside;
        if (r.outside <= 5)
          std::printf("outside at (%d, %d): %d vs [%d, %d]\n", x, y, av, lo,
                      hi);
      }
    }
  }
  return r;
}

void ExpectAgreement(const CameraIntrinsics& color,
                     const CameraIntrinsics& depth,
                     const Rigid3d& depth_from_color, double min_coverage) {
  const double scale = 0.001;
  const Rigid3d world_from_color(Eigen::Quaterniond::Identity(),
                                 Eigen::Vector3d(0.4, 0, 0));
  const cv::Mat d =
      RenderDepth(depth, world_from_color * depth_from_color.Inverse(), scale);
  const cv::Mat g = RenderDepth(color, world_from_color, scale);
  const DepthRegistration reg(depth, color, depth_from_color.Inverse(), scale);
  const cv::Mat a = reg.Register(d);
  ASSERT_EQ(a.size(), g.size());
  const Agreement r = Compare(a, g, d, color, depth, depth_from_color, scale);
  EXPECT_GT(r.compared, 0.9 * color.width * color.height);
  EXPECT_EQ(r.outside, 0) << "of " << r.compared;
  EXPECT_LT(r.shadow, 0.02 * color.width * color.height);
  // Where the depth camera sees the point, the registered depth has it.
  EXPECT_GE(r.covered, min_coverage * r.reference)
      << r.covered << " of " << r.reference;
}

TEST(DepthRegistration, AgreesWithDepthRenderedFromTheColourCamera) {
  ExpectAgreement(SyntheticBagOptions::DefaultColor(),
                  SyntheticBagOptions::DefaultDepth(),
                  SyntheticBagOptions::DefaultDepthFromColor(), 0.995);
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
  ExpectAgreement(color, depth, SyntheticBagOptions::DefaultDepthFromColor(),
                  0.97);
  // Centre-only splatting leaves about 3 of 4 colour pixels empty.
  const cv::Mat d = RenderDepth(
      depth, SyntheticBagOptions::DefaultDepthFromColor().Inverse(), 0.001);
  DepthRegistrationOptions centre_only;
  centre_only.splat_footprint = false;
  const cv::Mat a =
      DepthRegistration(depth, color,
                        SyntheticBagOptions::DefaultDepthFromColor().Inverse(),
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
  const Rigid3d color_from_depth(Eigen::Quaterniond::Identity(),
                                 Eigen::Vector3d(-0.5, 0, 0));
  cv::Mat d(1, 41, CV_16UC1, cv::Scalar(0));
  // colour pixel uc: x_c / z = (uc - 20) / 10 -> x_d = x_c + 0.5.
  // uc = 18: far z = 5: x_c = -1, x_d = -0.5 -> u_d = 20 - 1 = 19.
  //          near z = 0.5: x_c = -0.1, x_d = 0.4 -> u_d = 20 + 8 = 28.
  d.at<uint16_t>(0, 19) = 5000;
  d.at<uint16_t>(0, 28) = 500;
  DepthRegistrationOptions centre_only;
  centre_only.splat_footprint = false;
  const cv::Mat a =
      DepthRegistration(c, c, color_from_depth, 0.001, centre_only).Register(d);
  EXPECT_EQ(a.at<uint16_t>(0, 18), 500);
}

}  // namespace
}  // namespace treemorph::recording
