#pragma once

// Cost functors of the depth-aware bundle adjustment, Eq. (2) of the paper
// (Sec. "Single-Side Reconstruction"):
//
//   J = sum_c sum_p rho(E_o(c,p)) + rho(E_i(c,p))
//   E_o(c,p) = || x_p - K_o [R_c|t_c] X_p ||^2                (colour pixels)
//   E_i(c,p) = || K_i [R_i|t_i] Xbar_p - K_i [R_i|t_i][R_c|t_c] X_p ||^2
//                                                             (IR pixels)
//
// where Xbar_p is the point observed by the depth sensor in the colour
// camera frame (the keypoint back-projected with its measured depth) and
// [R_i|t_i] = ir_from_color. Because the IR camera sits one stereo baseline
// away from the colour camera, E_i measures the depth error as the disparity
// it causes in the IR image, in the same unit as the sensor's own noise.
//
// Parameter blocks follow COLMAP: qvec (w, x, y, z; unit, on
// ceres::QuaternionManifold) and tvec of cam_from_world, and the 3D point.
// Intrinsics are stored in the functor (fixed), as in COLMAP's
// BundleAdjuster with fixed cameras.

#include <ceres/autodiff_cost_function.h>
#include <ceres/rotation.h>

#include <array>
#include <vector>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/geometry.h"

namespace treemorph {

inline constexpr int kMaxCameraParams = 12;

namespace internal {

template <typename T>
inline void CamFromWorld(const T* qvec, const T* tvec, const T* x_world,
                         T* x_cam) {
  ceres::UnitQuaternionRotatePoint(qvec, x_world, x_cam);
  x_cam[0] += tvec[0];
  x_cam[1] += tvec[1];
  x_cam[2] += tvec[2];
}

template <typename T>
inline void Project(CameraModelId model, const std::array<double, kMaxCameraParams>& p,
                    const T* x_cam, T* uv) {
  T params[kMaxCameraParams];
  for (int i = 0; i < kMaxCameraParams; ++i) params[i] = T(p[i]);
  ImageFromNormalized(model, params, x_cam[0] / x_cam[2], x_cam[1] / x_cam[2],
                      &uv[0], &uv[1]);
}

inline std::array<double, kMaxCameraParams> PackParams(
    const std::vector<double>& params) {
  std::array<double, kMaxCameraParams> p{};
  for (size_t i = 0; i < params.size() && i < p.size(); ++i) p[i] = params[i];
  return p;
}

}  // namespace internal

// E_o: reprojection of X_p into the colour camera against the keypoint.
// The observation and the camera parameters must use the same pixel
// convention (COLMAP's, when both come from a COLMAP model).
class ReprojectionCost {
 public:
  ReprojectionCost(const CameraIntrinsics& camera,
                   const Eigen::Vector2d& observed_px)
      : model_(camera.model),
        params_(internal::PackParams(camera.params)),
        observed_(observed_px) {}

  static ceres::CostFunction* Create(const CameraIntrinsics& camera,
                                     const Eigen::Vector2d& observed_px) {
    return new ceres::AutoDiffCostFunction<ReprojectionCost, 2, 4, 3, 3>(
        new ReprojectionCost(camera, observed_px));
  }

  template <typename T>
  bool operator()(const T* qvec, const T* tvec, const T* point,
                  T* residual) const {
    T x_cam[3];
    internal::CamFromWorld(qvec, tvec, point, x_cam);
    T uv[2];
    internal::Project(model_, params_, x_cam, uv);
    residual[0] = uv[0] - T(observed_.x());
    residual[1] = uv[1] - T(observed_.y());
    return true;
  }

 private:
  CameraModelId model_;
  std::array<double, kMaxCameraParams> params_;
  Eigen::Vector2d observed_;
};

// E_i: the observed 3D point Xbar (colour camera frame, metres) and the
// estimated point R_c X_p + t_c, both carried into the IR camera through
// ir_from_color and projected with the IR intrinsics; the residual is their
// difference in IR pixels. The projection of Xbar is constant and is
// computed once in the constructor.
class DepthIrCost {
 public:
  DepthIrCost(const CameraIntrinsics& ir, const Rigid3d& ir_from_color,
              const Eigen::Vector3d& observed_in_color)
      : model_(ir.model),
        params_(internal::PackParams(ir.params)),
        ir_from_color_r_(ir_from_color.RotationMatrix()),
        ir_from_color_t_(ir_from_color.translation) {
    const Eigen::Vector3d x_ir =
        ir_from_color_r_ * observed_in_color + ir_from_color_t_;
    double uv[2];
    internal::Project(model_, params_, x_ir.data(), uv);
    observed_ir_px_ = Eigen::Vector2d(uv[0], uv[1]);
  }

  static ceres::CostFunction* Create(const CameraIntrinsics& ir,
                                     const Rigid3d& ir_from_color,
                                     const Eigen::Vector3d& observed_in_color) {
    return new ceres::AutoDiffCostFunction<DepthIrCost, 2, 4, 3, 3>(
        new DepthIrCost(ir, ir_from_color, observed_in_color));
  }

  const Eigen::Vector2d& observed_ir_px() const { return observed_ir_px_; }

  template <typename T>
  bool operator()(const T* qvec, const T* tvec, const T* point,
                  T* residual) const {
    T x_color[3];
    internal::CamFromWorld(qvec, tvec, point, x_color);
    T x_ir[3];
    for (int r = 0; r < 3; ++r) {
      x_ir[r] = T(ir_from_color_t_[r]);
      for (int c = 0; c < 3; ++c) {
        x_ir[r] += T(ir_from_color_r_(r, c)) * x_color[c];
      }
    }
    T uv[2];
    internal::Project(model_, params_, x_ir, uv);
    residual[0] = uv[0] - T(observed_ir_px_.x());
    residual[1] = uv[1] - T(observed_ir_px_.y());
    return true;
  }

 private:
  CameraModelId model_;
  std::array<double, kMaxCameraParams> params_;
  Eigen::Matrix3d ir_from_color_r_;
  Eigen::Vector3d ir_from_color_t_;
  Eigen::Vector2d observed_ir_px_;
};

// Fallback of E_i for a rig with neither an IR camera nor a stereo
// baseline: with an identity ir_from_color the two projections of E_i lie on
// the same ray and carry no depth information, so the depth is compared in
// 3D instead, scaled to pixels by focal / depth:
//   r = (f / zbar) * ((R_c X_p + t_c) - Xbar).
class DepthPointCost {
 public:
  DepthPointCost(double focal_px, const Eigen::Vector3d& observed_in_color)
      : scale_(focal_px / observed_in_color.z()),
        observed_(observed_in_color) {}

  static ceres::CostFunction* Create(double focal_px,
                                     const Eigen::Vector3d& observed_in_color) {
    return new ceres::AutoDiffCostFunction<DepthPointCost, 3, 4, 3, 3>(
        new DepthPointCost(focal_px, observed_in_color));
  }

  template <typename T>
  bool operator()(const T* qvec, const T* tvec, const T* point,
                  T* residual) const {
    T x_color[3];
    internal::CamFromWorld(qvec, tvec, point, x_color);
    for (int i = 0; i < 3; ++i) {
      residual[i] = T(scale_) * (x_color[i] - T(observed_[i]));
    }
    return true;
  }

 private:
  double scale_;
  Eigen::Vector3d observed_;
};

}  // namespace treemorph
