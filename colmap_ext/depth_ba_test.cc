#include "colmap_ext/depth_ba.h"

#include <ceres/numeric_diff_cost_function.h>
#include <gtest/gtest.h>

#include <memory>
#include <random>

#include "colmap_ext/depth_ba_cost_functions.h"
#include "colmap_ext/pixel_convention.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

CameraIntrinsics Pinhole(double f, int w, int h) {
  CameraIntrinsics c;
  c.model = CameraModelId::kPinhole;
  c.width = w;
  c.height = h;
  c.params = {f, f * 1.01, (w - 1) / 2.0 + 3.0, (h - 1) / 2.0 - 2.0};
  return c;
}

CameraIntrinsics OpenCvCamera() {
  CameraIntrinsics c;
  c.model = CameraModelId::kOpenCv;
  c.width = 640;
  c.height = 480;
  c.params = {610, 612, 321, 238, -0.05, 0.01, 0.001, -0.0005};
  return c;
}

Rigid3d RandomPose(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  Eigen::Vector4d q(1 + 0.1 * n(rng), 0.1 * n(rng), 0.1 * n(rng), 0.1 * n(rng));
  q.normalize();
  return Rigid3d(Eigen::Quaterniond(q[0], q[1], q[2], q[3]),
                 Eigen::Vector3d(0.2 * n(rng), 0.1 * n(rng), 0.3 * n(rng)));
}

// Compares autodiff Jacobians of `cost` with central numeric differences of
// the same functor, at a point near but not at the optimum.
template <typename Functor, int kResiduals>
void ExpectJacobiansMatchNumeric(Functor* functor_for_numeric,
                                 ceres::CostFunction* autodiff, const double* q,
                                 const double* t, const double* x) {
  ceres::NumericDiffCostFunction<Functor, ceres::CENTRAL, kResiduals, 4, 3, 3>
      numeric(functor_for_numeric);
  const std::unique_ptr<ceres::CostFunction> owned(autodiff);
  const double* params[3] = {q, t, x};
  test::ExpectJacobiansMatch(
      *autodiff, numeric, params,
      {1e-5, test::JacobianTolerance::Scale::kOnePlusNumeric, 1e-9});
}

TEST(DepthBaCostFunctions, ZeroResidualAtTruth) {
  std::mt19937_64 rng(7);
  const CameraIntrinsics color = OpenCvCamera();
  CameraIntrinsics ir = Pinhole(590, 640, 480);
  Rigid3d ir_from_color(Eigen::Quaterniond(Eigen::AngleAxisd(
                            0.01, Eigen::Vector3d(0.2, 1, 0).normalized())),
                        Eigen::Vector3d(-0.059, 0.001, 0.002));
  for (int trial = 0; trial < 20; ++trial) {
    const Rigid3d cam_from_world = RandomPose(rng);
    const Eigen::Vector3d x_cam(0.3 * (trial % 5 - 2), 0.1 * (trial % 3 - 1),
                                1.0 + 0.2 * trial);
    const Eigen::Vector3d x_world = cam_from_world.Inverse() * x_cam;
    Eigen::Vector2d uv;
    ASSERT_TRUE(color.ImageFromCamera(x_cam, &uv));
    double q[4], t[3];
    QuaternionToColmap(cam_from_world.rotation, q);
    for (int k = 0; k < 3; ++k) t[k] = cam_from_world.translation[k];
    const double* params[3] = {q, t, x_world.data()};
    double r[3];
    std::unique_ptr<ceres::CostFunction> e_o(
        ReprojectionCost::Create(color, uv));
    ASSERT_TRUE(e_o->Evaluate(params, r, nullptr));
    EXPECT_NEAR(r[0], 0, 1e-8);
    EXPECT_NEAR(r[1], 0, 1e-8);
    std::unique_ptr<ceres::CostFunction> e_i(
        DepthIrCost::Create(ir, ir_from_color, x_cam));
    ASSERT_TRUE(e_i->Evaluate(params, r, nullptr));
    EXPECT_NEAR(r[0], 0, 1e-8);
    EXPECT_NEAR(r[1], 0, 1e-8);
    std::unique_ptr<ceres::CostFunction> e_p(
        DepthPointCost::Create(600, x_cam));
    ASSERT_TRUE(e_p->Evaluate(params, r, nullptr));
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(r[k], 0, 1e-8);
  }
}

TEST(DepthBaCostFunctions, DepthErrorBecomesIrDisparity) {
  // A point 1 cm deeper than measured, straight ahead: with a horizontal
  // baseline b the IR residual is horizontal, about f * b * dz / z^2.
  CameraIntrinsics ir = Pinhole(600, 640, 480);
  ir.params = {600, 600, 319.5, 239.5};
  Rigid3d ir_from_color;
  ir_from_color.translation = Eigen::Vector3d(-0.06, 0, 0);
  const double z = 1.5, dz = 0.01;
  DepthIrCost cost(ir, ir_from_color, Eigen::Vector3d(0, 0, z));
  const double q[4] = {1, 0, 0, 0}, t[3] = {0, 0, 0};
  const double x[3] = {0, 0, z + dz};
  double r[2];
  cost(q, t, x, r);
  EXPECT_NEAR(r[0], 600 * 0.06 * (1 / z - 1 / (z + dz)), 1e-9);
  EXPECT_NEAR(r[1], 0, 1e-12);
}

TEST(DepthBaCostFunctions, AutodiffJacobiansMatchNumeric) {
  std::mt19937_64 rng(11);
  const CameraIntrinsics color = OpenCvCamera();
  const CameraIntrinsics ir = Pinhole(590, 640, 480);
  Rigid3d ir_from_color;
  ir_from_color.translation = Eigen::Vector3d(-0.059, 0, 0);
  for (int trial = 0; trial < 5; ++trial) {
    const Rigid3d pose = RandomPose(rng);
    double q[4], t[3];
    QuaternionToColmap(pose.rotation, q);
    for (int k = 0; k < 3; ++k) t[k] = pose.translation[k];
    const Eigen::Vector3d x_cam(0.1 * trial - 0.2, 0.05, 1.2 + 0.3 * trial);
    const Eigen::Vector3d x_world =
        pose.Inverse() * x_cam + Eigen::Vector3d(0.01, -0.02, 0.015);
    const Eigen::Vector2d obs(300 + trial, 250 - trial);
    ExpectJacobiansMatchNumeric<ReprojectionCost, 2>(
        new ReprojectionCost(color, obs), ReprojectionCost::Create(color, obs),
        q, t, x_world.data());
    ExpectJacobiansMatchNumeric<DepthIrCost, 2>(
        new DepthIrCost(ir, ir_from_color, x_cam),
        DepthIrCost::Create(ir, ir_from_color, x_cam), q, t, x_world.data());
    ExpectJacobiansMatchNumeric<DepthPointCost, 3>(
        new DepthPointCost(600, x_cam), DepthPointCost::Create(600, x_cam), q,
        t, x_world.data());
  }
}

// A synthetic side: cameras moving along x looking at points 1-3 m away;
// the "SfM" model is the truth scaled by 0.37 with pose noise; depth maps are
// rendered from the true points with stereo-like noise.
struct SyntheticSide {
  Rig rig;
  Reconstruction truth;
  Reconstruction sfm;
  std::vector<DepthObservation> obs;
  double depth_noise_rms_m = 0;  // RMS of the injected depth noise
};

SyntheticSide MakeSide(double depth_sigma_m, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0, 1);
  std::uniform_real_distribution<double> uni(0, 1);
  SyntheticSide s;
  s.rig.color = Pinhole(500, 640, 480);
  s.rig.ir = Pinhole(480, 640, 480);
  s.rig.has_ir = true;
  s.rig.ir_from_color.translation = Eigen::Vector3d(-0.06, 0, 0);
  ModelCamera cam;
  cam.camera_id = 1;
  cam.model_id = 1;
  cam.width = 640;
  cam.height = 480;
  cam.params =
      CameraParamsColmapFromOpenCv(CameraModelId::kPinhole, s.rig.color.params);
  s.truth.cameras.push_back(cam);
  const int num_images = 12;
  const int num_points = 300;
  for (int p = 0; p < num_points; ++p) {
    ModelPoint3D pt;
    pt.point3D_id = p + 1;
    pt.xyz = Eigen::Vector3d(-0.5 + 3.0 * uni(rng), 1.0 + 2.0 * uni(rng),
                             -0.8 + 1.6 * uni(rng));
    s.truth.points3D.push_back(pt);
  }
  for (int i = 0; i < num_images; ++i) {
    ModelImage im;
    im.image_id = i + 1;
    im.camera_id = 1;
    im.name = "frame" + std::to_string(i) + ".png";
    // Camera looks along +y (world), moving along x: cam z = world y.
    Eigen::Matrix3d world_from_cam;
    world_from_cam << 1, 0, 0, 0, 0, 1, 0, -1, 0;
    const Eigen::Vector3d centre(0.2 * i, 0, 0.02 * std::sin(i));
    const Rigid3d wfc(Eigen::Quaterniond(world_from_cam), centre);
    im.cam_from_world = wfc.Inverse();
    s.truth.images.push_back(im);
  }
  // Observations.
  for (auto& im : s.truth.images) {
    for (auto& pt : s.truth.points3D) {
      Eigen::Vector2d uv;
      const Eigen::Vector3d xc = im.cam_from_world * pt.xyz;
      if (!s.rig.color.ImageFromCamera(xc, &uv)) continue;
      if (uv.x() < 2 || uv.y() < 2 || uv.x() > 637 || uv.y() > 477) continue;
      ModelPoint2D p2;
      p2.xy = ColmapFromOpenCvPixel(
          uv + Eigen::Vector2d(0.3 * n(rng), 0.3 * n(rng)));
      p2.point3D_id = pt.point3D_id;
      pt.track.push_back(
          {im.image_id, static_cast<point2D_t>(im.points2D.size())});
      im.points2D.push_back(p2);
    }
  }
  s.truth.Reindex();
  // SfM model: truth in an arbitrary similarity frame with noise.
  s.sfm = s.truth;
  for (auto& im : s.sfm.images) {
    im.cam_from_world.translation +=
        Eigen::Vector3d(0.003 * n(rng), 0.003 * n(rng), 0.003 * n(rng));
  }
  for (auto& pt : s.sfm.points3D) {
    pt.xyz += Eigen::Vector3d(0.004 * n(rng), 0.004 * n(rng), 0.004 * n(rng));
  }
  Sim3d arbitrary;
  arbitrary.scale = 0.37;
  arbitrary.rotation = Eigen::Quaterniond(
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()));
  arbitrary.translation = Eigen::Vector3d(1, -2, 0.5);
  ApplySimilarity(arbitrary, &s.sfm);
  s.sfm.Reindex();
  // Depth observations from the truth (the sensor does not know the model).
  for (size_t i = 0; i < s.truth.images.size(); ++i) {
    const auto& im = s.truth.images[i];
    for (size_t k = 0; k < im.points2D.size(); ++k) {
      const auto* pt = s.truth.FindPoint3D(im.points2D[k].point3D_id);
      const Eigen::Vector3d xc = im.cam_from_world * pt->xyz;
      DepthObservation o;
      o.image_index = i;
      o.point2D_idx = static_cast<point2D_t>(k);
      o.point3D_id = pt->point3D_id;
      o.uv_opencv = OpenCvFromColmapPixel(im.points2D[k].xy);
      o.depth_m = xc.z() + depth_sigma_m * xc.z() * xc.z() * n(rng);
      s.depth_noise_rms_m += (o.depth_m - xc.z()) * (o.depth_m - xc.z());
      const Eigen::Vector2d ray = s.rig.color.CameraFromImage(o.uv_opencv);
      o.x_color = Eigen::Vector3d(ray.x(), ray.y(), 1.0) * o.depth_m;
      s.obs.push_back(o);
    }
  }
  s.depth_noise_rms_m = std::sqrt(s.depth_noise_rms_m / s.obs.size());
  return s;
}

double ScaleOf(const Reconstruction& rec) {
  // Distance between first and last camera centre.
  const Eigen::Vector3d a =
      rec.images.front().cam_from_world.Inverse().translation;
  const Eigen::Vector3d b =
      rec.images.back().cam_from_world.Inverse().translation;
  return (a - b).norm();
}

TEST(DepthBa, RecoversMetricScaleAndPoses) {
  SyntheticSide s = MakeSide(/*depth_sigma_m=*/0.003, 3);
  const double true_length = ScaleOf(s.truth);
  const MetricScaleReport scale = EstimateMetricScale(s.sfm, s.obs);
  EXPECT_NEAR(scale.median_ratio, 1 / 0.37, 0.02 / 0.37);
  ApplySimilarity(scale.world_metric_from_world_model, &s.sfm);
  EXPECT_NEAR(ScaleOf(s.sfm) / true_length, 1.0, 0.01);

  DepthBundleAdjustmentOptions options;
  options.print_progress = false;
  const DepthBundleAdjustmentReport report =
      DepthBundleAdjust(s.rig, s.obs, options, &s.sfm);
  EXPECT_GT(report.num_depth_residuals, 1000u);
  EXPECT_LT(report.rms_reprojection_px, 0.5);  // 0.3 px noise
  // The residual depth error cannot fall much below the sensor noise (the
  // points are shared by many frames) nor stay above it.
  EXPECT_LT(report.rms_depth_m, 1.05 * s.depth_noise_rms_m);
  EXPECT_GT(report.rms_depth_m, 0.8 * s.depth_noise_rms_m);
  // Scale after BA: the depth noise (3 mm/m^2 stereo-like, ~2000 obs)
  // averages to well below 0.3 %.
  EXPECT_NEAR(ScaleOf(s.sfm) / true_length, 1.0, 0.003);
}

// A keypoint on a silhouette whose depth pixel belongs to the surface behind
// (or a wrong track) is not evidence about its 3D point: the association gate
// must leave it out of E_i, so that 10 % such observations, 0.6-1.2 m behind,
// neither bias the scale nor the poses.
TEST(DepthBa, AssociationGateDropsDepthOfAnotherSurface) {
  SyntheticSide s = MakeSide(/*depth_sigma_m=*/0.003, 5);
  const double true_length = ScaleOf(s.truth);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> uni(0, 1);
  size_t corrupted = 0;
  for (DepthObservation& o : s.obs) {
    if (uni(rng) >= 0.1) continue;
    const double behind = 0.6 + 0.6 * uni(rng);
    o.x_color *= (o.depth_m + behind) / o.depth_m;
    o.depth_m += behind;
    ++corrupted;
  }
  ASSERT_GT(corrupted, 100u);
  const MetricScaleReport scale = EstimateMetricScale(s.sfm, s.obs);
  ApplySimilarity(scale.world_metric_from_world_model, &s.sfm);
  Reconstruction ungated = s.sfm;

  DepthBundleAdjustmentOptions options;
  options.print_progress = false;
  const DepthBundleAdjustmentReport report =
      DepthBundleAdjust(s.rig, s.obs, options, &s.sfm);
  // Every corrupted observation is gated (its error is > 0.6 m, the gate is
  // at most max(9 cm, 10 cm) up to 3 m) and few good ones (the gate is > 3
  // sigma of the noise).
  EXPECT_GE(report.num_depth_gated, corrupted);
  EXPECT_LT(report.num_depth_gated, corrupted + s.obs.size() / 50);
  EXPECT_NEAR(ScaleOf(s.sfm) / true_length, 1.0, 0.003);

  options.depth_gate_sigmas = 0;  // the gate off: the same data biases E_i
  const DepthBundleAdjustmentReport r0 =
      DepthBundleAdjust(s.rig, s.obs, options, &ungated);
  EXPECT_EQ(r0.num_depth_gated, 0u);
  EXPECT_GT(std::abs(ScaleOf(ungated) / true_length - 1.0),
            std::abs(ScaleOf(s.sfm) / true_length - 1.0));
}

TEST(DepthBa, OptionsChecked) {
  DepthBundleAdjustmentOptions o;
  o.huber_depth_px = 0;
  EXPECT_THROW(o.Check(), std::invalid_argument);
  o = DepthBundleAdjustmentOptions();
  o.max_num_iterations = -1;
  EXPECT_THROW(o.Check(), std::invalid_argument);
  DepthObservationOptions d;
  d.max_depth_m = 0.05;
  EXPECT_THROW(d.Check(), std::invalid_argument);
}

TEST(DepthBa, TooFewDepthObservationsIsAnError) {
  SyntheticSide s = MakeSide(0.003, 4);
  s.obs.resize(5);
  EXPECT_THROW(EstimateMetricScale(s.sfm, s.obs), std::runtime_error);
}

}  // namespace
}  // namespace treemorph
