#include "semantic/trunk_fit.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

#include "colmap_ext/trunk_frame_set.h"
#include "semantic/cylinder.h"
#include "semantic/trunk_frame_measure.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

CameraIntrinsics TestCamera() {
  CameraIntrinsics cam;
  cam.model = CameraModelId::kPinhole;
  cam.width = 640;
  cam.height = 480;
  cam.params = {600.0, 600.0, 319.5, 239.5};
  return cam;
}

// Ray parameter of the first hit of the ray t * dir with the cylinder, or -1.
double HitCylinder(const Cylinder& c, const Eigen::Vector3d& dir) {
  const Eigen::Vector3d a = c.axis;
  const Eigen::Vector3d o = -c.point;  // ray origin relative to the axis point
  const Eigen::Vector3d dp = dir - dir.dot(a) * a;
  const Eigen::Vector3d op = o - o.dot(a) * a;
  const double qa = dp.squaredNorm(), qb = 2 * dp.dot(op),
               qc = op.squaredNorm() - c.radius * c.radius;
  const double disc = qb * qb - 4 * qa * qc;
  if (disc < 0) return -1;
  const double t = (-qb - std::sqrt(disc)) / (2 * qa);
  return t > 0 ? t : -1;
}

struct SyntheticFrame {
  TrunkFrameInput input;
  Cylinder truth;
};

// Renders a trunk (cylinder) in front of a background wall at 2 m, as a
// stereo RGB-D camera sees it:
//  * colour: bark brown with texture on leafy green, anti-aliased by 4 x 4
//    supersampling, noise sigma 3 grey levels;
//  * depth: ray-cast z with Gaussian noise sigma_z = 1 mm (z / 0.75 m)^2,
//    quantised to 1 mm; foreground fattening (stereo matching windows that
//    straddle the silhouette take the trunk's disparity): background pixels
//    within `fattening_px` of the trunk get the depth of the nearest trunk
//    pixel; and flying pixels (30% of the pixels 2-4 px further out get a
//    depth anywhere between the trunk and the wall).
// The polygon spans rows 120-360 and is 4 px wider than the silhouette on
// both sides (annotation slack that lets fattened pixels in).
SyntheticFrame RenderTrunk(const Cylinder& truth, double fattening_px,
                           unsigned seed, double row_top = 120,
                           double row_bottom = 360) {
  const CameraIntrinsics cam = TestCamera();
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const double z_wall = 2.0;
  cv::Mat depth(cam.height, cam.width, CV_32F);
  cv::Mat trunk_mask = cv::Mat::zeros(cam.height, cam.width, CV_8U);
  cv::Mat color(cam.height, cam.width, CV_8UC3);
  auto ray = [&](double u, double v) {
    const Eigen::Vector2d x = cam.CameraFromImage(Eigen::Vector2d(u, v));
    return Eigen::Vector3d(x.x(), x.y(), 1.0);
  };
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const double t = HitCylinder(truth, ray(u, v));
      if (t > 0) {
        trunk_mask.at<uint8_t>(v, u) = 255;
        depth.at<float>(v, u) = static_cast<float>(t);
      } else {
        depth.at<float>(v, u) = static_cast<float>(z_wall);
      }
      int hits = 0;
      for (int i = 0; i < 4; ++i) {
        for (int j = 0; j < 4; ++j) {
          hits += HitCylinder(truth, ray(u - 0.375 + 0.25 * i,
                                         v - 0.375 + 0.25 * j)) > 0;
        }
      }
      const double c = hits / 16.0;
      const double tex = 8.0 * std::sin(0.9 * v + 0.3 * u) + 3.0 * g(rng);
      const double bg_tex = 10.0 * std::sin(0.21 * u) * std::cos(0.17 * v);
      for (int ch = 0; ch < 3; ++ch) {
        const double trunk_col = (ch == 0 ? 60 : ch == 1 ? 75 : 100) + tex;
        const double bg_col = (ch == 0 ? 50 : ch == 1 ? 150 : 70) + bg_tex;
        color.at<cv::Vec3b>(v, u)[ch] = cv::saturate_cast<uint8_t>(
            c * trunk_col + (1 - c) * bg_col + 3.0 * g(rng));
      }
    }
  }
  // Fattening and flying pixels from the distance to the trunk.
  cv::Mat not_trunk = 255 - trunk_mask, dist, labels;
  cv::distanceTransform(not_trunk, dist, labels, cv::DIST_L2, 5,
                        cv::DIST_LABEL_PIXEL);
  std::vector<cv::Point> label_pixel(cam.width * cam.height + 1);
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      if (trunk_mask.at<uint8_t>(v, u)) {
        label_pixel[labels.at<int>(v, u)] = cv::Point(u, v);
      }
    }
  }
  cv::Mat out = depth.clone();
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const float d = dist.at<float>(v, u);
      if (d <= 0.0f) continue;
      const cv::Point near = label_pixel[labels.at<int>(v, u)];
      const float z_near = depth.at<float>(near.y, near.x);
      if (d <= fattening_px) {
        out.at<float>(v, u) = z_near;
      } else if (d <= fattening_px + 2.0 && u01(rng) < 0.3) {
        out.at<float>(v, u) =
            static_cast<float>(z_near + u01(rng) * (z_wall - z_near));
      }
    }
  }
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      float& z = out.at<float>(v, u);
      const double sigma = 0.001 * std::pow(z / 0.75, 2.0);
      z = static_cast<float>(std::round((z + sigma * g(rng)) * 1000.0) /
                             1000.0);
    }
  }
  SyntheticFrame f;
  f.truth = truth;
  f.input.camera = cam;
  f.input.depth_m = out;
  f.input.color = color;
  Eigen::Vector3d np, nm;
  EXPECT_TRUE(ProjectedCylinderBoundaries(truth, &np, &nm));
  const Eigen::Matrix3d kinv_t = cam.K().transpose().inverse();
  Eigen::Vector3d l1 = kinv_t * np, l2 = kinv_t * nm;
  auto x_at = [](const Eigen::Vector3d& l, double y) {
    return -(l(1) * y + l(2)) / l(0);
  };
  const double row_mid = 0.5 * (row_top + row_bottom);
  if (x_at(l1, row_mid) > x_at(l2, row_mid)) std::swap(l1, l2);
  f.input.polygon = {{x_at(l1, row_top) - 4, row_top},
                     {x_at(l2, row_top) + 4, row_top},
                     {x_at(l2, row_bottom) + 4, row_bottom},
                     {x_at(l1, row_bottom) - 4, row_bottom}};
  return f;
}

Cylinder TruthCylinder() {
  Cylinder c;
  c.point = Eigen::Vector3d(0.02, 0.0, 0.75);
  c.axis = Eigen::Vector3d(0.05, -1.0, 0.12).normalized();
  c.radius = 0.03;
  return c;
}

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(
             std::min(1.0, std::abs(a.normalized().dot(b.normalized())))) *
         180.0 / M_PI;
}

// The full fit (depth + 2D constraints) recovers the 60 mm diameter within
// 1 mm although 2 px of foreground fattening and flying pixels surround the
// trunk; the depth-only fit absorbs the fattened pixels (they lie up to
// 2 px x 1.25 mm/px outside the true surface at the silhouette) and comes
// out too large, as the paper reports for real data.
TEST(TrunkFitTest, SyntheticFrameWithAndWithout2dConstraints) {
  const Cylinder truth = TruthCylinder();
  const SyntheticFrame f = RenderTrunk(truth, 2.0, 1);
  TrunkFitOptions opt;
  const TrunkFitResult full = FitTrunkFrame(f.input, opt);
  ASSERT_EQ(full.status, TrunkFitStatus::kOk) << full.message;
  opt.use_2d_constraints = false;
  const TrunkFitResult depth_only = FitTrunkFrame(f.input, opt);
  ASSERT_EQ(depth_only.status, TrunkFitStatus::kOk) << depth_only.message;
  const double e_full = 1000 * (full.diameter_m() - 2 * truth.radius);
  const double e_depth = 1000 * (depth_only.diameter_m() - 2 * truth.radius);
  std::printf(
      "[ synthetic ] diameter error: with 2D constraints %+.2f mm, "
      "depth only %+.2f mm (truth 60 mm; lines %.2f / %.2f px)\n",
      e_full, e_depth, full.left_line_residual_px, full.right_line_residual_px);
  EXPECT_LT(std::abs(e_full), 1.0);
  EXPECT_GT(e_depth, 0.0);
  EXPECT_GT(std::abs(e_depth), std::abs(e_full));
  EXPECT_LT(AngleDeg(full.cylinder.axis, truth.axis), 2.0);
  // The axis passes through the true axis (at the inlier centroid's foot).
  const Eigen::Vector3d d = full.cylinder.point - truth.point;
  EXPECT_LT((d - d.dot(truth.axis) * truth.axis).norm(), 0.002);
  EXPECT_LT(full.cylinder.axis.y(), 0.0);  // points up in the image
  EXPECT_TRUE(full.lines.found());
  EXPECT_LT(full.left_line_residual_px, 1.0);
  EXPECT_LT(full.right_line_residual_px, 1.0);
  // Height extent: the polygon spans 240 rows at 0.75 m (about 0.3 m).
  EXPECT_GT(full.height_m(), 0.25);
  EXPECT_LT(full.height_m(), 0.35);
  EXPECT_GT(full.num_inliers, full.num_points / 2);
  EXPECT_LT(full.rms_distance_m, 3 * full.depth_sigma_m);
}

// A short trunk segment far below the image centre, as the synthetic rows'
// trunks between the ground and the canopy (22 rows, 20 px wide): its two
// boundary lines are almost parallel and their convergence, which is all
// they tell about the axis' tilt in depth, is 0.3 px over the segment --
// far below the edge noise. The 2D terms must then leave the tilt to the
// depth points (and still fix the silhouette): the axis stays within a few
// degrees and the diameter within a couple of millimetres of the truth.
// A cost that weighs a segment's direction as if it were measured over the
// focal length tilted the axis by tens of degrees here.
TEST(TrunkFitTest, ShortSegmentKeepsTheAxis) {
  Cylinder truth;
  truth.point = Eigen::Vector3d(0.03, 0.27, 1.6);
  // 12 degrees towards the camera (the synthetic rows' camera tilt) and
  // 3 degrees sideways.
  truth.axis = Eigen::Vector3d(std::sin(3 * M_PI / 180),
                               -std::cos(12 * M_PI / 180),
                               std::sin(12 * M_PI / 180))
                   .normalized();
  truth.radius = 0.03;
  double sum_axis = 0.0, max_axis = 0.0, sum_diam = 0.0;
  const int n = 4;
  for (int seed = 0; seed < n; ++seed) {
    const SyntheticFrame f = RenderTrunk(truth, 1.0, 20 + seed, 330, 352);
    TrunkFitOptions opt;
    const TrunkFitResult r = FitTrunkFrame(f.input, opt);
    ASSERT_EQ(r.status, TrunkFitStatus::kOk) << r.message;
    const double a = AngleDeg(r.cylinder.axis, truth.axis);
    const double e = 1000 * (r.diameter_m() - 2 * truth.radius);
    std::printf("[ short ] seed %d: axis %.2f deg, diameter %+.2f mm, lines "
                "%.2f / %.2f px\n", seed, a, e, r.left_line_residual_px,
                r.right_line_residual_px);
    sum_axis += a;
    max_axis = std::max(max_axis, a);
    sum_diam += std::abs(e);
  }
  EXPECT_LT(sum_axis / n, 3.0);
  EXPECT_LT(max_axis, 4.0);
  EXPECT_LT(sum_diam / n, 2.5);
}

TEST(TrunkFitTest, CleanDepthDepthOnlyIsAccurate) {
  const Cylinder truth = TruthCylinder();
  const SyntheticFrame f = RenderTrunk(truth, 0.0, 2);
  TrunkFitOptions opt;
  opt.use_2d_constraints = false;
  const TrunkFitResult r = FitTrunkFrame(f.input, opt);
  ASSERT_EQ(r.status, TrunkFitStatus::kOk) << r.message;
  // ~15000 points with 1 mm noise: the curvature pins the radius to well
  // under a millimetre when the edges are clean.
  EXPECT_NEAR(r.diameter_m(), 2 * truth.radius, 0.0015);
}

TEST(TrunkFitTest, NeighbourMasksRestrictThePoints) {
  const Cylinder truth = TruthCylinder();
  SyntheticFrame f = RenderTrunk(truth, 2.0, 3);
  TrunkFitOptions opt;
  std::vector<Eigen::Vector3d> all, some;
  std::vector<Eigen::Vector2i> px;
  ExtractTrunkPoints(f.input, opt, &all, &px);
  // A neighbour at the same pose whose polygon covers the upper half only.
  TrunkNeighborMask n;
  n.camera = f.input.camera;
  n.polygon = {{0, 0}, {639, 0}, {639, 240}, {0, 240}};
  f.input.neighbors.push_back(n);
  ExtractTrunkPoints(f.input, opt, &some, &px);
  EXPECT_GT(some.size(), all.size() / 3);
  EXPECT_LT(some.size(), 2 * all.size() / 3);
  for (const auto& x : some) EXPECT_LE(x.y() / x.z() * 600 + 239.5, 240.5);
}

TEST(TrunkFitTest, FailuresReturnStatus) {
  const Cylinder truth = TruthCylinder();
  SyntheticFrame f = RenderTrunk(truth, 0.0, 4);
  TrunkFitOptions opt;
  // No depth in the polygon.
  SyntheticFrame empty = f;
  empty.input.depth_m = cv::Mat(480, 640, CV_32F, cv::Scalar(0));
  TrunkFitResult r = FitTrunkFrame(empty.input, opt);
  EXPECT_EQ(r.status, TrunkFitStatus::kTooFewPoints);
  EXPECT_STREQ(TrunkFitStatusName(r.status), "too_few_points");
  // A featureless colour image: no boundary lines.
  SyntheticFrame flat = f;
  flat.input.color = cv::Mat(480, 640, CV_8UC3, cv::Scalar(90, 90, 90));
  r = FitTrunkFrame(flat.input, opt);
  EXPECT_EQ(r.status, TrunkFitStatus::kNoEdges);
  // Radius limits that exclude the trunk.
  opt.use_2d_constraints = false;
  opt.ransac.min_radius_m = 0.06;
  opt.ransac.max_radius_m = 0.2;
  r = FitTrunkFrame(f.input, opt);
  EXPECT_NE(r.status, TrunkFitStatus::kOk);
}

TEST(TrunkFitTest, RejectsInvalidInput) {
  const Cylinder truth = TruthCylinder();
  const SyntheticFrame f = RenderTrunk(truth, 0.0, 5);
  const TrunkFitOptions opt;
  auto expect_message = [&](TrunkFrameInput in, const std::string& text) {
    test::ExpectInvalidArgumentNaming([&] { FitTrunkFrame(in, opt); }, text);
  };
  TrunkFrameInput in = f.input;
  in.polygon.resize(2);
  expect_message(in, "fewer than 3 points");
  in = f.input;
  in.polygon[1] = Eigen::Vector2d(700, 100);
  expect_message(in, "outside the image");
  in = f.input;
  in.depth_m = cv::Mat();
  expect_message(in, "empty depth");
  in = f.input;
  in.depth_m = cv::Mat(480, 640, CV_16U, cv::Scalar(0));
  expect_message(in, "CV_32F");
  in = f.input;
  in.depth_m = cv::Mat(240, 320, CV_32F, cv::Scalar(0));
  expect_message(in, "size");
  in = f.input;
  in.color = cv::Mat();
  expect_message(in, "colour image");
  in = f.input;
  TrunkNeighborMask n;
  n.camera = in.camera;
  n.polygon = {{1, 1}, {2, 2}};
  in.neighbors.push_back(n);
  expect_message(in, "neighbour trunk polygon");

  auto expect_field = [](TrunkFitOptions o, const std::string& field) {
    test::ExpectInvalidArgumentNaming([&] { o.Check(); }, field);
  };
  TrunkFitOptions o;
  o.depth_sigma_at_1m_m = 0;
  expect_field(o, "depth_sigma_at_1m_m");
  o = {};
  o.depth_effective_samples = 0;
  expect_field(o, "depth_effective_samples");
  o = {};
  o.edge_sigma_px = 0;
  expect_field(o, "edge_sigma_px");
  o = {};
  o.line_max_angle_deg = 95;
  expect_field(o, "line_max_angle_deg");
  o = {};
  o.line_max_offset_px = -1;
  expect_field(o, "line_max_offset_px");
  o = {};
  o.min_points = 3;
  expect_field(o, "min_points");
  o = {};
  o.max_depth_m = 0.05;
  expect_field(o, "max_depth_m");
  o = {};
  o.ransac.max_radius_m = 0.001;
  expect_field(o, "max_radius_m");
  o = {};
  o.edges.search_px = 0;
  expect_field(o, "search_px");
}

TEST(TrunkFrameMeasureTest, BandRowsAndPlainEstimate) {
  EXPECT_EQ(ParseBandRows("band rows 133-154 (tape band found by colour)"),
            std::make_optional(std::make_pair(133, 154)));
  EXPECT_FALSE(ParseBandRows("left edge: colour").has_value());
  // Plain estimate on clean synthetic depth: biased small by about
  // 0.87 r / D (the median visible depth lies behind the front point).
  const Cylinder truth = TruthCylinder();
  const SyntheticFrame f = RenderTrunk(truth, 0.0, 6);
  std::vector<Eigen::Vector2d> tight = f.input.polygon;
  tight[0].x() += 4;
  tight[3].x() += 4;
  tight[1].x() -= 4;
  tight[2].x() -= 4;
  const auto plain = PlainTrunkDiameter(f.input.depth_m, f.input.camera, tight,
                                        std::make_pair(200, 260));
  ASSERT_TRUE(plain.has_value());
  const double d = 2 * truth.radius;
  EXPECT_LT(*plain, d);
  EXPECT_GT(*plain, d * (1 - 2.0 * truth.radius / 0.75));
}

// Real frames (orchard row 96): the full fit on a few frames against the
// caliper. The row's intrinsics are an assumption (a few percent of scale)
// and depth is misregistered by a few pixels, so the bound is loose: a
// mean absolute error under 6 mm over these frames and no frame off by
// more than 12 mm (the plain estimate's MAE over the row is 4.0 mm).
TEST(TrunkFitTest, RealOrchardFramesAgainstCaliper) {
  const auto real = test::RealDataDir();
  if (!real) GTEST_SKIP() << "no ../shared/data/real (real data not present)";
  const TrunkFrameSet set =
      TrunkFrameSet::Load(*real + "/orchard-trunks-row96");
  const TrunkFitOptions opt;
  double sum = 0;
  int n = 0;
  for (const Frame& frame : set.frames()) {
    if (frame.stem != "003" && frame.stem != "010" && frame.stem != "030" &&
        frame.stem != "050" && frame.stem != "070" && frame.stem != "090") {
      continue;
    }
    const auto ann = set.ReadAnnotation(frame);
    ASSERT_TRUE(ann.has_value());
    TrunkFrameInput in;
    in.camera = set.rig().color;
    in.depth_m = set.ReadDepthMetres(frame);
    in.color = set.ReadColor(frame);
    in.polygon = ann->ShapesOfKind(AnnotationKind::kTrunk).front()->points;
    const TrunkFitResult r = FitTrunkFrame(in, opt);
    ASSERT_EQ(r.status, TrunkFitStatus::kOk) << frame.stem << ": " << r.message;
    const TrunkGroundTruth* gt = set.FindGroundTruth(frame.stem);
    ASSERT_NE(gt, nullptr);
    const double e = 1000 * (r.diameter_m() - gt->diameter_m);
    std::printf("[ real ] %s: %.1f mm vs caliper %.1f mm (%+.1f)\n",
                frame.stem.c_str(), 1000 * r.diameter_m(),
                1000 * gt->diameter_m, e);
    EXPECT_LT(std::abs(e), 12.0) << frame.stem;
    sum += std::abs(e);
    ++n;
  }
  ASSERT_EQ(n, 6);
  EXPECT_LT(sum / n, 6.0);
}

}  // namespace
}  // namespace treemorph
