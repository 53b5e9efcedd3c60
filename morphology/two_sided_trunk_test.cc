#include "morphology/two_sided_trunk.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "semantic/trunk_fit.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

constexpr double kRadius = 0.04;
constexpr double kHeight = 0.3;
constexpr double kFocal = 433.0;
// Autodiff Jacobians against central differences: within 1e-5 (1 + |autodiff
// entry|); the residuals are not compared.
const test::JacobianTolerance kJacobianTolerance{
    1e-5, test::JacobianTolerance::Scale::kOnePlusAutodiff, std::nullopt};

Plane FlatGround() {
  return Plane{Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ()};
}

Cylinder TrueTrunk() {
  Cylinder c;
  c.point = Eigen::Vector3d(0.0, 0.0, 0.0);
  c.axis = Eigen::Vector3d(0.03, -0.02, 1.0).normalized();
  c.radius = kRadius;
  return c;
}

// A camera at `centre` looking along -y (front, sign = +1) or +y (back, -1),
// x right, y down (world -z).
Rigid3d CamFromWorld(const Eigen::Vector3d& centre, double sign) {
  const Eigen::Vector3d z(0.0, -sign, 0.0), y(0.0, 0.0, -1.0);
  const Eigen::Vector3d x = y.cross(z);
  Eigen::Matrix3d world_from_cam;
  world_from_cam << x, y, z;
  return Rigid3d(world_from_cam, centre).Inverse();
}

Eigen::Vector3d CameraCentre(double sign) {
  return Eigen::Vector3d(0.0, 1.3 * sign, 0.5);
}

struct SideSpec {
  double sign = 1.0;  // +1 front (seen from +y), -1 back
  Eigen::Vector3d axis_offset = Eigen::Vector3d::Zero();
  double depth_scale = 1.0;    // points scaled about the camera centre
  double radial_bias_m = 0.0;  // points this much outside the surface
  int num_points = 8000;       // over heights [0.1, 0.5]
  double sigma = 0.0015;
  double outlier_fraction = 0.05;
};

// Half a cylinder (the visible arc, +-70 degrees about the direction to the
// camera) of the true trunk shifted by axis_offset, heights 0.1-0.5 m along
// the axis, isotropic noise, outliers in a box around the trunk.
TwoSidedTrunkSideInput MakeSide(const SideSpec& spec, std::mt19937_64* rng) {
  Cylinder c = TrueTrunk();
  c.point += spec.axis_offset;
  Eigen::Vector3d e1 = c.axis.cross(Eigen::Vector3d::UnitX()).normalized();
  Eigen::Vector3d e2 = c.axis.cross(e1);
  // e_view: unit, perpendicular to the axis, towards the camera.
  const Eigen::Vector3d to_cam = CameraCentre(spec.sign) - c.point;
  const Eigen::Vector3d view =
      (to_cam - to_cam.dot(c.axis) * c.axis).normalized();
  const double phi0 = std::atan2(view.dot(e2), view.dot(e1));
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> n(0.0, spec.sigma);
  TwoSidedTrunkSideInput side;
  const Eigen::Vector3d cam = CameraCentre(spec.sign);
  for (int i = 0; i < spec.num_points; ++i) {
    Eigen::Vector3d x;
    if (u(*rng) < spec.outlier_fraction) {
      x = c.point + Eigen::Vector3d(0.2 * u(*rng) - 0.1, 0.2 * u(*rng) - 0.1,
                                    0.1 + 0.4 * u(*rng));
    } else {
      const double phi = phi0 + (u(*rng) - 0.5) * 2.0 * (70.0 * M_PI / 180.0);
      const double s = 0.1 + 0.4 * u(*rng);
      x = c.point + s * c.axis +
          (kRadius + spec.radial_bias_m) *
              (std::cos(phi) * e1 + std::sin(phi) * e2);
      x = cam + spec.depth_scale * (x - cam);
      x += Eigen::Vector3d(n(*rng), n(*rng), n(*rng));
    }
    side.points.push_back(x);
  }
  // The side's own (rough) cylinder: where its data are, perturbed.
  Cylinder initial = c;
  initial.point = cam + spec.depth_scale * (c.point - cam) +
                  Eigen::Vector3d(0.01, -0.008, 0.0);
  initial.axis = (c.axis + Eigen::Vector3d(0.03, 0.02, 0.0)).normalized();
  initial.radius = 0.055;
  side.initial = initial;
  return side;
}

// Observed boundary lines of cylinder `c` in three frames of one side.
void AddEdgeFrames(const Cylinder& c, double sign,
                   TwoSidedTrunkSideInput* side) {
  for (double dx : {-0.3, 0.0, 0.3}) {
    TrunkEdgeFrame f;
    f.cam_from_world =
        CamFromWorld(CameraCentre(sign) + Eigen::Vector3d(dx, 0, 0), sign);
    f.focal_px = kFocal;
    Cylinder cc;
    cc.axis = f.cam_from_world.RotationMatrix() * c.axis;
    cc.point = f.cam_from_world * c.point;
    cc.radius = c.radius;
    Eigen::Vector3d np, nm;
    ASSERT_TRUE(ProjectedCylinderBoundaries(cc, &np, &nm));
    f.line_normals = {np, nm};
    // Segment ends: two bearings in each boundary plane, near the band.
    for (const Eigen::Vector3d& n : f.line_normals) {
      std::array<Eigen::Vector3d, 2> ends;
      for (int k = 0; k < 2; ++k) {
        const Eigen::Vector3d x = cc.point + (k == 0 ? 0.3 : 0.35) * cc.axis;
        ends[k] = x - x.dot(n) * n;
      }
      f.line_ends.push_back(ends);
    }
    side->frames.push_back(f);
  }
}

// Standard deviation of the radius of a side's arc fit (N slice points,
// noise sigma): the +-60 degree central arc (max_arc_deg) correlates the
// radius with the centre's depth and the axis tilt, so the variance is well
// above the full circle's sigma^2 / N; 30 sigma^2 / N bounds it (the Monte
// Carlo test below measures about 26). Tolerances are 4 of these standard
// deviations.
double RadiusStd(double sigma, int n_slice) {
  return std::sqrt(30.0 / n_slice) * sigma;
}
double RadiusTolerance(double sigma, int n_slice) {
  return 4.0 * RadiusStd(sigma, n_slice);
}

TEST(WorldCylinderBoundaryLineCostTest, ZeroAtTruthAndJacobianMatchesNumeric) {
  const Cylinder c = TrueTrunk();
  TwoSidedTrunkSideInput side;
  AddEdgeFrames(c, 1.0, &side);
  Eigen::Vector3d e1, e2;
  e1 = c.axis.cross(Eigen::Vector3d::UnitX()).normalized();
  e2 = c.axis.cross(e1);
  for (const TrunkEdgeFrame& f : side.frames) {
    for (const Eigen::Vector3d& obs : f.line_normals) {
      WorldCylinderBoundaryLineCost cost(obs, f.cam_from_world, c.point, e1, e2,
                                         kFocal);
      double axis[3] = {c.axis.x(), c.axis.y(), c.axis.z()};
      double offset[2] = {0, 0};
      double r = c.radius;
      double res[3];
      ASSERT_TRUE(cost(axis, offset, &r, res));
      for (double v : res) EXPECT_NEAR(v, 0.0, 1e-9);
      // Jacobians at a perturbed state: autodiff against central differences.
      double axis_p[3] = {axis[0] + 0.01, axis[1] - 0.02, axis[2]};
      double offset_p[2] = {0.003, -0.002};
      double r_p = 0.045;
      std::unique_ptr<ceres::CostFunction> ad(
          WorldCylinderBoundaryLineCost::Create(obs, f.cam_from_world, c.point,
                                                e1, e2, kFocal));
      std::unique_ptr<ceres::CostFunction> nd(
          new ceres::NumericDiffCostFunction<WorldCylinderBoundaryLineCost,
                                             ceres::CENTRAL, 3, 3, 2, 1>(
              new WorldCylinderBoundaryLineCost(obs, f.cam_from_world, c.point,
                                                e1, e2, kFocal)));
      const double* params[3] = {axis_p, offset_p, &r_p};
      test::ExpectJacobiansMatch(*ad, *nd, params, kJacobianTolerance);
    }
  }
}

TEST(WorldCylinderBoundaryEndsCostTest, ZeroAtTruthAndJacobianMatchesNumeric) {
  const Cylinder c = TrueTrunk();
  TwoSidedTrunkSideInput side;
  AddEdgeFrames(c, 1.0, &side);
  const Eigen::Vector3d e1 =
      c.axis.cross(Eigen::Vector3d::UnitX()).normalized();
  const Eigen::Vector3d e2 = c.axis.cross(e1);
  for (const TrunkEdgeFrame& f : side.frames) {
    for (size_t k = 0; k < f.line_normals.size(); ++k) {
      WorldCylinderBoundaryEndsCost cost(f.line_normals[k], f.line_ends[k],
                                         f.cam_from_world, c.point, e1, e2,
                                         kFocal);
      double axis[3] = {c.axis.x(), c.axis.y(), c.axis.z()};
      double offset[2] = {0, 0};
      double r = c.radius;
      double res[2];
      ASSERT_TRUE(cost(axis, offset, &r, res));
      EXPECT_NEAR(res[0], 0.0, 1e-9);
      EXPECT_NEAR(res[1], 0.0, 1e-9);
      // A 1 mm larger radius moves the boundary by about 1 mm at the trunk:
      // f * 0.001 / distance pixels.
      double r1 = c.radius + 0.001;
      ASSERT_TRUE(cost(axis, offset, &r1, res));
      const double px = kFocal * 0.001 / 1.3;
      EXPECT_NEAR(std::abs(res[0]), px, 0.15 * px);
      std::unique_ptr<ceres::CostFunction> ad(
          WorldCylinderBoundaryEndsCost::Create(
              f.line_normals[k], f.line_ends[k], f.cam_from_world, c.point, e1,
              e2, kFocal));
      std::unique_ptr<ceres::CostFunction> nd(
          new ceres::NumericDiffCostFunction<WorldCylinderBoundaryEndsCost,
                                             ceres::CENTRAL, 2, 3, 2, 1>(
              new WorldCylinderBoundaryEndsCost(
                  f.line_normals[k], f.line_ends[k], f.cam_from_world, c.point,
                  e1, e2, kFocal)));
      double axis_p[3] = {axis[0] + 0.01, axis[1] - 0.02, axis[2]};
      double offset_p[2] = {0.003, -0.002};
      double r_p = 0.045;
      const double* params[3] = {axis_p, offset_p, &r_p};
      test::ExpectJacobiansMatch(*ad, *nd, params, kJacobianTolerance);
    }
  }
}

TEST(WorldCylinderBoundaryLineCostTest, FailsWhenCameraInsideCylinder) {
  Cylinder c = TrueTrunk();
  c.point = CameraCentre(1.0);
  WorldCylinderBoundaryLineCost cost(
      Eigen::Vector3d::UnitX(), CamFromWorld(CameraCentre(1.0), 1.0), c.point,
      Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(), kFocal);
  double axis[3] = {0, 0, 1}, offset[2] = {0, 0}, r = 0.04, res[3];
  EXPECT_FALSE(cost(axis, offset, &r, res));
}

TEST(TwoSidedTrunkTest, HeightHelpers) {
  const Plane g{Eigen::Vector3d(0, 0, 0.1), Eigen::Vector3d::UnitZ()};
  Cylinder c;
  c.point = Eigen::Vector3d(1, 2, 5);
  c.axis = Eigen::Vector3d(0.6, 0, 0.8);
  const Eigen::Vector3d p = AxisPointAtHeight(c, g, 0.5);
  EXPECT_NEAR(p.z(), 0.1 + 0.5 * 0.8, 1e-12);
  EXPECT_NEAR(HeightAlongAxis(c, g, p), 0.5, 1e-12);
  EXPECT_NEAR(HeightAlongAxis(c, g, p + Eigen::Vector3d(0, 1, 0)), 0.5, 1e-12);
}

TEST(TwoSidedTrunkTest, SharedRadiusWithOffsetAxesNoiseAndOutliers) {
  std::mt19937_64 rng(11);
  SideSpec f, b;
  f.sign = 1.0;
  b.sign = -1.0;
  b.axis_offset = Eigen::Vector3d(0.004, -0.003, 0.0);  // residual misalignment
  TwoSidedTrunkInput in;
  in.front = MakeSide(f, &rng);
  in.back = MakeSide(b, &rng);
  in.ground = FlatGround();
  in.measurement_height_m = kHeight;
  TwoSidedTrunkOptions o;
  o.point_sigma_m = f.sigma;
  const TwoSidedTrunkResult r = FitTwoSidedTrunk(in, o);
  ASSERT_EQ(r.status, "ok");
  ASSERT_TRUE(r.diameter_m && r.front.diameter_m && r.back.diameter_m);
  const int n = r.front.num_slice_points + r.back.num_slice_points;
  EXPECT_GT(r.front.num_slice_points, 1500);
  const double tol = RadiusTolerance(f.sigma, n);
  EXPECT_NEAR(r.radius_m, kRadius, tol) << "tol " << tol;
  EXPECT_NEAR(*r.diameter_m, 2 * r.radius_m, 1e-12);
  EXPECT_NEAR(*r.front.diameter_m / 2, kRadius,
              RadiusTolerance(f.sigma, r.front.num_slice_points));
  EXPECT_NEAR(*r.back.diameter_m / 2, kRadius,
              RadiusTolerance(b.sigma, r.back.num_slice_points));
  // Each side keeps its own axis: the offset is recovered, not averaged in.
  ASSERT_TRUE(r.axis_offset_m);
  EXPECT_NEAR(*r.axis_offset_m, 0.005, 0.0015);
  const Cylinder t = TrueTrunk();
  const Eigen::Vector3d truth_f = AxisPointAtHeight(t, in.ground, kHeight);
  Cylinder tb = t;
  tb.point += b.axis_offset;
  const Eigen::Vector3d truth_b = AxisPointAtHeight(tb, in.ground, kHeight);
  EXPECT_LT((r.front.joint_cylinder.point - truth_f).head<2>().norm(), 0.0015);
  EXPECT_LT((r.back.joint_cylinder.point - truth_b).head<2>().norm(), 0.0015);
  EXPECT_LT(std::acos(std::min(1.0, r.front.joint_cylinder.axis.dot(t.axis))),
            0.02);
  EXPECT_NEAR(r.front.rms_m, f.sigma, 0.4 * f.sigma);  // radial part
  EXPECT_GT(r.trunk.axis.z(), 0.99);
}

// The variance model behind RadiusTolerance: over 20 seeds the single-side
// radius scatters with std below RadiusStd (and above a third of it: the
// test would catch a fit that ignores the data).
TEST(TwoSidedTrunkTest, MonteCarloRadiusSpreadMatchesTolerance) {
  std::vector<double> radii;
  int n = 0;
  for (int seed = 0; seed < 20; ++seed) {
    std::mt19937_64 rng(100 + seed);
    SideSpec f;
    f.num_points = 2000;
    f.outlier_fraction = 0.0;
    TwoSidedTrunkInput in;
    in.front = MakeSide(f, &rng);
    in.ground = FlatGround();
    in.measurement_height_m = kHeight;
    TwoSidedTrunkOptions o;
    o.point_sigma_m = f.sigma;
    const TwoSidedTrunkResult r = FitTwoSidedTrunk(in, o);
    ASSERT_EQ(r.status, "one_side_only");
    radii.push_back(r.radius_m);
    n = r.front.num_slice_points;
  }
  double mean = 0, var = 0;
  for (double v : radii) mean += v / radii.size();
  for (double v : radii) var += (v - mean) * (v - mean) / (radii.size() - 1);
  const double model = RadiusStd(0.0015, n);
  EXPECT_LT(std::sqrt(var), model);
  EXPECT_GT(std::sqrt(var), 0.33 * model);
  EXPECT_NEAR(mean, kRadius, 3 * model / std::sqrt(20.0));
}

// A depth scale error of one side (points scaled by k about its camera)
// scales that side's arc: its radius alone is k r. With equal weights per
// side the shared radius is the mean of the two sides' curvatures.
TEST(TwoSidedTrunkTest, OneSideFitsBiasedByDepthScaleJointFitAverages) {
  std::mt19937_64 rng(5);
  SideSpec f, b;
  f.sign = 1.0;
  f.depth_scale = 1.04;
  b.sign = -1.0;
  b.depth_scale = 0.98;
  TwoSidedTrunkInput in;
  in.front = MakeSide(f, &rng);
  in.back = MakeSide(b, &rng);
  in.ground = FlatGround();
  in.measurement_height_m = kHeight;
  TwoSidedTrunkOptions o;
  o.point_sigma_m = f.sigma;
  const TwoSidedTrunkResult r = FitTwoSidedTrunk(in, o);
  ASSERT_EQ(r.status, "ok");
  const double tf = RadiusTolerance(f.sigma, r.front.num_slice_points);
  const double tb = RadiusTolerance(b.sigma, r.back.num_slice_points);
  EXPECT_NEAR(*r.front.diameter_m / 2, 1.04 * kRadius, tf);
  EXPECT_NEAR(*r.back.diameter_m / 2, 0.98 * kRadius, tb);
  EXPECT_NEAR(r.radius_m, 1.01 * kRadius, std::max(tf, tb));
  // The joint value lies between the two one-side values.
  EXPECT_LT(r.radius_m, *r.front.diameter_m / 2);
  EXPECT_GT(r.radius_m, *r.back.diameter_m / 2);
}

// The boundary lines of the annotated frames fix the silhouette: with the
// depth points 2 mm outside the true surface (foreground fattening, a TSDF
// skirt), the depth-only radius is 2 mm too large; with the edge terms it
// stays near the true radius (the lines weigh far more in the radius than
// the n_eff = 4 depth measurements of a +-60 degree arc), in both forms of
// E_l (the synthetic segments have exact tilt).
TEST(TwoSidedTrunkTest, EdgeTermsCorrectARadialDepthBias) {
  std::mt19937_64 rng(9);
  SideSpec f;
  f.radial_bias_m = 0.002;
  TwoSidedTrunkInput in;
  in.front = MakeSide(f, &rng);
  AddEdgeFrames(TrueTrunk(), 1.0, &in.front);
  in.ground = FlatGround();
  in.measurement_height_m = kHeight;
  TwoSidedTrunkOptions o;
  o.point_sigma_m = f.sigma;
  const TwoSidedTrunkResult with = FitTwoSidedTrunk(in, o);
  o.edge_residual = "normal";
  const TwoSidedTrunkResult with_normal = FitTwoSidedTrunk(in, o);
  o.use_edges = false;
  const TwoSidedTrunkResult without = FitTwoSidedTrunk(in, o);
  ASSERT_EQ(with.status, "one_side_only");
  ASSERT_EQ(without.status, "one_side_only");
  EXPECT_EQ(with.front.num_edge_terms, 6);
  EXPECT_EQ(without.front.num_edge_terms, 0);
  EXPECT_NEAR(without.radius_m, kRadius + f.radial_bias_m,
              RadiusTolerance(f.sigma, without.front.num_slice_points));
  EXPECT_LT(std::abs(with.radius_m - kRadius), 0.25 * f.radial_bias_m);
  EXPECT_LT(std::abs(with_normal.radius_m - kRadius), 0.25 * f.radial_bias_m);
  EXPECT_LT(with.front.rms_edge_px, 0.5);
}

// A failed line detection (here: the lines of a trunk twice as wide, as
// when Canny locks onto the polygon's or a shadow's edges) disagrees with
// the depth-only cylinder and is left out; the good frames are kept.
TEST(TwoSidedTrunkTest, GrossLineFailuresAreGatedOut) {
  std::mt19937_64 rng(21);
  SideSpec f;
  TwoSidedTrunkInput in;
  in.front = MakeSide(f, &rng);
  AddEdgeFrames(TrueTrunk(), 1.0, &in.front);
  Cylinder wide = TrueTrunk();
  wide.radius = 2.0 * kRadius;
  TwoSidedTrunkSideInput bad;
  AddEdgeFrames(wide, 1.0, &bad);
  in.front.frames.push_back(bad.frames[1]);
  in.ground = FlatGround();
  in.measurement_height_m = kHeight;
  TwoSidedTrunkOptions o;
  o.point_sigma_m = f.sigma;
  const TwoSidedTrunkResult r = FitTwoSidedTrunk(in, o);
  ASSERT_EQ(r.status, "one_side_only");
  EXPECT_EQ(r.front.num_edge_terms, 6);
  EXPECT_EQ(r.front.num_edge_rejected, 2);
  EXPECT_NEAR(r.radius_m, kRadius,
              RadiusTolerance(f.sigma, r.front.num_slice_points));
  EXPECT_LT(r.front.rms_edge_px, 0.5);
}

// One side sees only a narrow arc (+-20 degrees) of its trunk: its depth
// cannot tell the true radius from a cylinder twice as wide touching the
// same arc (they differ by < 1 mm there). Here the points lie on that wide
// cylinder, so the depth-only fit runs off to 2 r, and no boundary line
// agrees with it. The side's initial cylinder (the per-frame fits, which
// used the lines) does agree with them: the lines are gated against it, and
// they bring the radius back.
TEST(TwoSidedTrunkTest, LinesGatedByTheInitialCylinderWhenTheDepthFitRunsOff) {
  const Cylinder truth = TrueTrunk();
  const Eigen::Vector3d cam = CameraCentre(1.0);
  const Eigen::Vector3d to_cam = cam - truth.point;
  const Eigen::Vector3d view =
      (to_cam - to_cam.dot(truth.axis) * truth.axis).normalized();
  const Eigen::Vector3d side_dir = truth.axis.cross(view);
  // The wide cylinder: radius 2 r, its front-most line = the truth's.
  const double wide_r = 2.0 * kRadius;
  const Eigen::Vector3d wide_centre = truth.point - kRadius * view;
  TwoSidedTrunkInput in;
  in.ground = FlatGround();
  in.measurement_height_m = kHeight;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double half_arc = kRadius * (20.0 * M_PI / 180.0);  // arc length
  for (int i = 0; i < 4000; ++i) {
    const double phi = (2.0 * u(rng) - 1.0) * half_arc / wide_r;
    const double s = 0.1 + 0.4 * u(rng);
    in.front.points.push_back(
        wide_centre + s * truth.axis +
        wide_r * (std::cos(phi) * view + std::sin(phi) * side_dir));
  }
  Cylinder initial = truth;
  initial.point += Eigen::Vector3d(0.002, -0.002, 0.0);
  initial.radius = kRadius * 1.1;
  in.front.initial = initial;
  AddEdgeFrames(truth, 1.0, &in.front);
  TwoSidedTrunkOptions o;
  o.point_sigma_m = 0.0015;
  const TwoSidedTrunkResult r = FitTwoSidedTrunk(in, o);
  ASSERT_EQ(r.status, "one_side_only");
  EXPECT_TRUE(r.front.edges_gated_by_initial);
  EXPECT_EQ(r.front.num_edge_terms, 6);
  EXPECT_NEAR(r.radius_m, kRadius, 0.1 * kRadius);
  // Without the lines the same side gives the wide cylinder.
  o.use_edges = false;
  const TwoSidedTrunkResult depth_only = FitTwoSidedTrunk(in, o);
  EXPECT_NEAR(depth_only.radius_m, wide_r, 0.1 * kRadius);
}

TEST(TwoSidedTrunkTest, MissingSideGivesOneSideOnly) {
  std::mt19937_64 rng(3);
  SideSpec f;
  TwoSidedTrunkInput in;
  in.front = MakeSide(f, &rng);
  in.ground = FlatGround();
  in.measurement_height_m = kHeight;
  TwoSidedTrunkOptions o;
  o.point_sigma_m = f.sigma;
  TwoSidedTrunkResult r = FitTwoSidedTrunk(in, o);
  EXPECT_EQ(r.status, "one_side_only");
  EXPECT_EQ(r.back.status, "not_seen");
  EXPECT_EQ(r.front.status, "ok");
  ASSERT_TRUE(r.diameter_m && r.front.diameter_m);
  EXPECT_FALSE(r.back.diameter_m);
  EXPECT_EQ(*r.diameter_m, *r.front.diameter_m);
  EXPECT_FALSE(r.axis_offset_m);

  // Back seen but without points in the slice (e.g. annotated far above).
  SideSpec b;
  b.sign = -1.0;
  in.back = MakeSide(b, &rng);
  for (auto& x : in.back.points) x.z() += 1.0;
  r = FitTwoSidedTrunk(in, o);
  EXPECT_EQ(r.status, "one_side_only");
  EXPECT_EQ(r.back.status, "too_few_points");

  // Neither side.
  in.front.initial.reset();
  in.back.initial.reset();
  r = FitTwoSidedTrunk(in, o);
  EXPECT_EQ(r.status, "no_side");
  EXPECT_FALSE(r.diameter_m);
}

TEST(TwoSidedTrunkTest, RejectsBadOptionsAndInput) {
  const auto bad = [](auto mutate) {
    TwoSidedTrunkOptions o;
    mutate(&o);
    return o;
  };
  EXPECT_THROW(bad([](auto* o) { o->slice_half_height_m = 0; }).Check(),
               std::invalid_argument);
  EXPECT_THROW(bad([](auto* o) { o->point_sigma_m = -1; }).Check(),
               std::invalid_argument);
  EXPECT_THROW(bad([](auto* o) { o->huber_sigmas = 0; }).Check(),
               std::invalid_argument);
  EXPECT_THROW(bad([](auto* o) { o->depth_effective_samples = 0; }).Check(),
               std::invalid_argument);
  EXPECT_THROW(bad([](auto* o) { o->edge_sigma_px = 0; }).Check(),
               std::invalid_argument);
  EXPECT_THROW(bad([](auto* o) { o->huber_edge_sigmas = 0; }).Check(),
               std::invalid_argument);
  EXPECT_THROW(bad([](auto* o) { o->edge_residual = "angle"; }).Check(),
               std::invalid_argument);
  EXPECT_THROW(bad([](auto* o) { o->max_arc_deg = 0; }).Check(),
               std::invalid_argument);
  EXPECT_THROW(bad([](auto* o) { o->max_arc_deg = 91; }).Check(),
               std::invalid_argument);
  EXPECT_THROW(bad([](auto* o) { o->edge_gate_m = 0; }).Check(),
               std::invalid_argument);
  EXPECT_THROW(bad([](auto* o) { o->initial_gate_m = 0; }).Check(),
               std::invalid_argument);
  EXPECT_THROW(bad([](auto* o) { o->gate_sigmas = 0; }).Check(),
               std::invalid_argument);
  EXPECT_THROW(bad([](auto* o) { o->num_rounds = 0; }).Check(),
               std::invalid_argument);
  EXPECT_THROW(bad([](auto* o) { o->min_radius_m = 0; }).Check(),
               std::invalid_argument);
  EXPECT_THROW(bad([](auto* o) { o->max_radius_m = 0.001; }).Check(),
               std::invalid_argument);
  EXPECT_THROW(bad([](auto* o) { o->min_points = 2; }).Check(),
               std::invalid_argument);
  EXPECT_THROW(bad([](auto* o) { o->max_num_iterations = 0; }).Check(),
               std::invalid_argument);
  test::ExpectInvalidArgumentNaming(
      [&] { bad([](auto* o) { o->gate_sigmas = 0; }).Check(); }, "gate_sigmas");
  TwoSidedTrunkInput in;
  in.ground.normal = Eigen::Vector3d(0, 0, 2);
  EXPECT_THROW(FitTwoSidedTrunk(in), std::invalid_argument);
  in.ground.normal = Eigen::Vector3d::UnitZ();
  in.measurement_height_m = -0.1;
  EXPECT_THROW(FitTwoSidedTrunk(in), std::invalid_argument);
}

}  // namespace
}  // namespace treemorph
