#include "colmap_ext/camera_models.h"

#include <ceres/jet.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

namespace treemorph {
namespace {

// Parameters with small distortion for every model (COLMAP order).
std::vector<double> SmallDistortionParams(CameraModelId model) {
  switch (model) {
    case CameraModelId::kSimplePinhole:
      return {500, 320, 240};
    case CameraModelId::kPinhole:
      return {500, 520, 320, 240};
    case CameraModelId::kSimpleRadial:
    case CameraModelId::kSimpleRadialFisheye:
      return {500, 320, 240, 0.02};
    case CameraModelId::kRadial:
    case CameraModelId::kRadialFisheye:
      return {500, 320, 240, 0.02, -0.005};
    case CameraModelId::kOpenCv:
      return {500, 520, 320, 240, 0.02, -0.005, 0.001, -0.002};
    case CameraModelId::kOpenCvFisheye:
      return {500, 520, 320, 240, 0.02, -0.005, 0.001, -0.0005};
    case CameraModelId::kFullOpenCv:
      return {500,   520,    320,   240,  0.02,  -0.005,
              0.001, -0.002, 0.001, 0.01, 0.002, -0.001};
    case CameraModelId::kFov:
      return {500, 520, 320, 240, 0.9};
    case CameraModelId::kThinPrismFisheye:
      return {500,   520,    320,   240,     0.02,  -0.005,
              0.001, -0.002, 0.001, -0.0005, 0.002, -0.001};
  }
  return {};
}

CameraIntrinsics Intrinsics(int model_id) {
  CameraIntrinsics c;
  c.model = static_cast<CameraModelId>(model_id);
  c.width = 640;
  c.height = 480;
  c.params = SmallDistortionParams(c.model);
  return c;
}

Eigen::Vector2d Project(CameraModelId model, const std::vector<double>& params,
                        double u, double v) {
  Eigen::Vector2d uv;
  ImageFromNormalized(model, params.data(), u, v, &uv.x(), &uv.y());
  return uv;
}

TEST(CameraModels, FindByIdAndName) {
  const char* names[kNumCameraModels] = {"SIMPLE_PINHOLE",
                                         "PINHOLE",
                                         "SIMPLE_RADIAL",
                                         "RADIAL",
                                         "OPENCV",
                                         "OPENCV_FISHEYE",
                                         "FULL_OPENCV",
                                         "FOV",
                                         "SIMPLE_RADIAL_FISHEYE",
                                         "RADIAL_FISHEYE",
                                         "THIN_PRISM_FISHEYE"};
  const int num_params[kNumCameraModels] = {3, 4, 4, 5, 8, 8, 12, 5, 4, 5, 12};
  for (int id = 0; id < kNumCameraModels; ++id) {
    const CameraModelInfo* info = FindCameraModel(id);
    ASSERT_NE(info, nullptr) << id;
    EXPECT_EQ(static_cast<int>(info->id), id);
    EXPECT_STREQ(info->name, names[id]);
    EXPECT_EQ(info->num_params, num_params[id]) << names[id];
    EXPECT_EQ(FindCameraModel(std::string(names[id])), info);
    // The params_info string lists num_params names.
    const std::string p = info->params_info;
    EXPECT_EQ(static_cast<int>(std::count(p.begin(), p.end(), ',')) + 1,
              info->num_params)
        << names[id];
    EXPECT_EQ(static_cast<int>(SmallDistortionParams(info->id).size()),
              info->num_params);
  }
  EXPECT_EQ(FindCameraModel(-1), nullptr);
  EXPECT_EQ(FindCameraModel(kNumCameraModels), nullptr);
  EXPECT_EQ(FindCameraModel(1000), nullptr);
  EXPECT_EQ(FindCameraModel(std::string("pinhole")), nullptr);
  EXPECT_EQ(FindCameraModel(std::string("")), nullptr);
  EXPECT_EQ(FindCameraModel(std::string("PINHOLE ")), nullptr);
}

TEST(CameraModels, KnownProjections) {
  // PINHOLE: (fx u + cx, fy v + cy).
  EXPECT_EQ(Project(CameraModelId::kPinhole, {500, 510, 320, 240}, 0.1, -0.2),
            Eigen::Vector2d(370, 138));
  // SIMPLE_RADIAL, k = 0.1, u = 0.5: r2 = 0.25, ud = 0.5 * (1 + 0.025).
  EXPECT_NEAR(
      (Project(CameraModelId::kSimpleRadial, {100, 50, 50, 0.1}, 0.5, 0) -
       Eigen::Vector2d(101.25, 50))
          .norm(),
      0, 1e-12);
  // OPENCV with k1 0.1, k2 0.01, p1 0.001, p2 0.002 at (0.2, 0.1):
  // ud = 0.2 + 0.2 * 0.005025 + 2 * 0.001 * 0.02 + 0.002 * 0.13 = 0.201305
  // vd = 0.1 + 0.1 * 0.005025 + 2 * 0.002 * 0.02 + 0.001 * 0.07 = 0.1006525
  EXPECT_NEAR((Project(CameraModelId::kOpenCv,
                       {100, 100, 0, 0, 0.1, 0.01, 0.001, 0.002}, 0.2, 0.1) -
               Eigen::Vector2d(20.1305, 10.06525))
                  .norm(),
              0, 1e-12);
  // Fisheye models without distortion are equidistant: r_d = atan(r).
  const double theta = std::atan(1.0);
  for (CameraModelId m :
       {CameraModelId::kOpenCvFisheye, CameraModelId::kThinPrismFisheye}) {
    std::vector<double> p(FindCameraModel(static_cast<int>(m))->num_params, 0);
    p[0] = p[1] = 100;
    EXPECT_NEAR((Project(m, p, 1, 0) - Eigen::Vector2d(100 * theta, 0)).norm(),
                0, 1e-12);
  }
  EXPECT_NEAR(
      Project(CameraModelId::kSimpleRadialFisheye, {100, 0, 0, 0}, 0, 1).y(),
      100 * theta, 1e-12);
  // RADIAL_FISHEYE: theta_d = theta (1 + k1 theta^2 + k2 theta^4).
  EXPECT_NEAR(
      Project(CameraModelId::kRadialFisheye, {100, 0, 0, 0.1, 0.01}, 1, 0).x(),
      100 * theta * (1 + 0.1 * theta * theta + 0.01 * std::pow(theta, 4)),
      1e-12);
  // THIN_PRISM_FISHEYE: radial, tangential and prism terms at the
  // equidistant point (uu, vv) = (theta, 0), r2 = theta^2:
  // ud = uu (1 + k1 r2) + p2 (r2 + 2 uu^2) + sx1 r2, vd = 2 p2 * 0 + p1 r2
  //      + sy1 r2.
  {
    const double k1 = 0.1, p1 = 0.002, p2 = 0.01, sx1 = 0.003, sy1 = -0.004;
    const double r2 = theta * theta;
    const Eigen::Vector2d uv =
        Project(CameraModelId::kThinPrismFisheye,
                {100, 200, 0, 0, k1, 0, p1, p2, 0, 0, sx1, sy1}, 1, 0);
    EXPECT_NEAR(uv.x(), 100 * (theta * (1 + k1 * r2) + 3 * p2 * r2 + sx1 * r2),
                1e-12);
    EXPECT_NEAR(uv.y(), 200 * (p1 * r2 + sy1 * r2), 1e-12);
  }
  // FULL_OPENCV radial factor is a ratio: k1 = 0.1, k4 = 0.1 cancels.
  EXPECT_NEAR(Project(CameraModelId::kFullOpenCv,
                      {100, 100, 0, 0, 0.1, 0, 0, 0, 0, 0.1, 0, 0}, 0.3, 0)
                  .x(),
              30, 1e-12);
  // FOV: r_d = atan(2 r tan(omega / 2)) / omega.
  const double omega = 0.9;
  EXPECT_NEAR(Project(CameraModelId::kFov, {100, 100, 0, 0, omega}, 0.5, 0).x(),
              100 * std::atan(2 * 0.5 * std::tan(omega / 2)) / omega, 1e-12);
}

TEST(CameraModels, CameraFromImageInvertsImageFromCamera) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> coord(-0.5, 0.5);
  std::uniform_real_distribution<double> depth(0.5, 20.0);
  for (int id = 0; id < kNumCameraModels; ++id) {
    SCOPED_TRACE(FindCameraModel(id)->name);
    const CameraIntrinsics camera = Intrinsics(id);
    for (int i = 0; i < 200; ++i) {
      const Eigen::Vector2d x(coord(rng), coord(rng));
      const double z = depth(rng);
      Eigen::Vector2d uv;
      ASSERT_TRUE(camera.ImageFromCamera(
          Eigen::Vector3d(x.x() * z, x.y() * z, z), &uv));
      const Eigen::Vector2d back = camera.CameraFromImage(uv);
      EXPECT_LT((back - x).norm(), 1e-9) << x.transpose();
    }
    // The principal point is the optical axis.
    Eigen::Vector2d uv;
    ASSERT_TRUE(camera.ImageFromCamera(Eigen::Vector3d(0, 0, 2), &uv));
    EXPECT_NEAR(
        (uv - Eigen::Vector2d(camera.PrincipalX(), camera.PrincipalY())).norm(),
        0, 1e-12);
    EXPECT_LT(camera.CameraFromImage(uv).norm(), 1e-12);
    // Points at or behind the camera do not project.
    EXPECT_FALSE(camera.ImageFromCamera(Eigen::Vector3d(0.1, 0.1, 0), &uv));
    EXPECT_FALSE(camera.ImageFromCamera(Eigen::Vector3d(0.1, 0.1, -1), &uv));
  }
}

TEST(CameraModels, IntrinsicsAccessors) {
  const CameraIntrinsics c =
      Intrinsics(static_cast<int>(CameraModelId::kOpenCv));
  EXPECT_EQ(c.FocalX(), 500);
  EXPECT_EQ(c.FocalY(), 520);
  EXPECT_EQ(c.PrincipalX(), 320);
  EXPECT_EQ(c.PrincipalY(), 240);
  Eigen::Matrix3d k;
  k << 500, 0, 320, 0, 520, 240, 0, 0, 1;
  EXPECT_EQ(c.K(), k);
  const CameraIntrinsics s =
      Intrinsics(static_cast<int>(CameraModelId::kSimpleRadial));
  EXPECT_EQ(s.FocalX(), 500);
  EXPECT_EQ(s.FocalY(), 500);
  EXPECT_EQ(s.PrincipalY(), 240);
}

// The Jet instantiation gives the double value and derivatives (w.r.t. u, v
// and every parameter) that match central differences.
TEST(CameraModels, JetMatchesDoubleAndNumericDerivatives) {
  constexpr int kN = 14;  // u, v, up to 12 params
  using Jet = ceres::Jet<double, kN>;
  const double points[][2] = {
      {0.1, -0.2}, {-0.35, 0.3}, {0.005, 0.002}};  // FOV: small-radius branch
  for (int id = 0; id < kNumCameraModels; ++id) {
    const auto model = static_cast<CameraModelId>(id);
    SCOPED_TRACE(FindCameraModel(id)->name);
    const std::vector<double> params = SmallDistortionParams(model);
    const int np = static_cast<int>(params.size());
    for (const auto& pt : points) {
      std::vector<Jet> jp(np);
      for (int k = 0; k < np; ++k) jp[k] = Jet(params[k], 2 + k);
      Jet px, py;
      ImageFromNormalized(model, jp.data(), Jet(pt[0], 0), Jet(pt[1], 1), &px,
                          &py);
      const Eigen::Vector2d value = Project(model, params, pt[0], pt[1]);
      EXPECT_NEAR(px.a, value.x(), 1e-12);
      EXPECT_NEAR(py.a, value.y(), 1e-12);
      // Central differences for every input.
      for (int d = 0; d < 2 + np; ++d) {
        const double h = 1e-6;
        std::vector<double> plus = params, minus = params;
        double up = pt[0], um = pt[0], vp = pt[1], vm = pt[1];
        if (d == 0) {
          up += h, um -= h;
        } else if (d == 1) {
          vp += h, vm -= h;
        } else {
          plus[d - 2] += h, minus[d - 2] -= h;
        }
        const Eigen::Vector2d numeric =
            (Project(model, plus, up, vp) - Project(model, minus, um, vm)) /
            (2 * h);
        // Values are ~500 px: tolerance from the O(h^2) truncation and the
        // rounding (1e-13 * 500 / 1e-6).
        EXPECT_NEAR(px.v[d], numeric.x(), 1e-4 * (1 + std::abs(numeric.x())))
            << "d=" << d;
        EXPECT_NEAR(py.v[d], numeric.y(), 1e-4 * (1 + std::abs(numeric.y())))
            << "d=" << d;
      }
      // d/d fx of px is the distorted u: never zero away from the axis.
      EXPECT_NE(px.v[2], 0.0);
    }
  }
}

}  // namespace
}  // namespace treemorph
