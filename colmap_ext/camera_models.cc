#include "colmap_ext/camera_models.h"
#include "colmap_ext/pixel_convention.h"

#include <Eigen/LU>
#include <stdexcept>

namespace treemorph {

namespace {

// id, name, count, info, fx, fy, cx, cy indices.
const CameraModelInfo kModels[kNumCameraModels] = {
    {CameraModelId::kSimplePinhole, "SIMPLE_PINHOLE", 3, "f, cx, cy", 0, 0, 1,
     2},
    {CameraModelId::kPinhole, "PINHOLE", 4, "fx, fy, cx, cy", 0, 1, 2, 3},
    {CameraModelId::kSimpleRadial, "SIMPLE_RADIAL", 4, "f, cx, cy, k", 0, 0, 1,
     2},
    {CameraModelId::kRadial, "RADIAL", 5, "f, cx, cy, k1, k2", 0, 0, 1, 2},
    {CameraModelId::kOpenCv, "OPENCV", 8, "fx, fy, cx, cy, k1, k2, p1, p2", 0,
     1, 2, 3},
    {CameraModelId::kOpenCvFisheye, "OPENCV_FISHEYE", 8,
     "fx, fy, cx, cy, k1, k2, k3, k4", 0, 1, 2, 3},
    {CameraModelId::kFullOpenCv, "FULL_OPENCV", 12,
     "fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6", 0, 1, 2, 3},
    {CameraModelId::kFov, "FOV", 5, "fx, fy, cx, cy, omega", 0, 1, 2, 3},
    {CameraModelId::kSimpleRadialFisheye, "SIMPLE_RADIAL_FISHEYE", 4,
     "f, cx, cy, k", 0, 0, 1, 2},
    {CameraModelId::kRadialFisheye, "RADIAL_FISHEYE", 5, "f, cx, cy, k1, k2", 0,
     0, 1, 2},
    {CameraModelId::kThinPrismFisheye, "THIN_PRISM_FISHEYE", 12,
     "fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, sx1, sy1", 0, 1, 2, 3},
};

const CameraModelInfo& InfoOrThrow(CameraModelId model) {
  const CameraModelInfo* info = FindCameraModel(static_cast<int>(model));
  if (!info) {
    throw std::invalid_argument("unknown camera model id " +
                                std::to_string(static_cast<int>(model)));
  }
  return *info;
}

std::vector<double> ConvertPrincipalPoint(CameraModelId model,
                                          std::vector<double> params,
                                          double (*convert)(double)) {
  const CameraModelInfo& info = InfoOrThrow(model);
  if (static_cast<int>(params.size()) != info.num_params) {
    throw std::invalid_argument(std::string(info.name) + " needs " +
                                std::to_string(info.num_params) +
                                " parameters, got " +
                                std::to_string(params.size()));
  }
  params[info.cx_idx] = convert(params[info.cx_idx]);
  params[info.cy_idx] = convert(params[info.cy_idx]);
  return params;
}

}  // namespace

const CameraModelInfo* FindCameraModel(int model_id) {
  if (model_id < 0 || model_id >= kNumCameraModels) return nullptr;
  return &kModels[model_id];
}

const CameraModelInfo* FindCameraModel(const std::string& name) {
  for (const auto& m : kModels) {
    if (name == m.name) return &m;
  }
  return nullptr;
}

const CameraModelInfo& CameraIntrinsics::info() const {
  return InfoOrThrow(model);
}
double CameraIntrinsics::FocalX() const { return params.at(info().focal_x_idx); }
double CameraIntrinsics::FocalY() const { return params.at(info().focal_y_idx); }
double CameraIntrinsics::PrincipalX() const { return params.at(info().cx_idx); }
double CameraIntrinsics::PrincipalY() const { return params.at(info().cy_idx); }

Eigen::Matrix3d CameraIntrinsics::K() const {
  Eigen::Matrix3d k = Eigen::Matrix3d::Identity();
  k(0, 0) = FocalX();
  k(1, 1) = FocalY();
  k(0, 2) = PrincipalX();
  k(1, 2) = PrincipalY();
  return k;
}

bool CameraIntrinsics::ImageFromCamera(const Eigen::Vector3d& x_cam,
                                       Eigen::Vector2d* uv) const {
  if (!(x_cam.z() > 0)) return false;
  ImageFromNormalized(model, params.data(), x_cam.x() / x_cam.z(),
                      x_cam.y() / x_cam.z(), &uv->x(), &uv->y());
  return true;
}

Eigen::Vector2d CameraIntrinsics::CameraFromImage(
    const Eigen::Vector2d& uv) const {
  // Initial guess without distortion, then Newton on the full model with a
  // numeric Jacobian (as COLMAP's IterativeUndistortion).
  Eigen::Vector2d x((uv.x() - PrincipalX()) / FocalX(),
                    (uv.y() - PrincipalY()) / FocalY());
  if (model == CameraModelId::kSimplePinhole ||
      model == CameraModelId::kPinhole) {
    return x;
  }
  constexpr int kMaxIterations = 100;
  constexpr double kStep = 1e-7;
  for (int it = 0; it < kMaxIterations; ++it) {
    Eigen::Vector2d f;
    ImageFromNormalized(model, params.data(), x.x(), x.y(), &f.x(), &f.y());
    const Eigen::Vector2d r = f - uv;
    if (r.squaredNorm() < 1e-20) break;
    Eigen::Matrix2d J;
    for (int d = 0; d < 2; ++d) {
      Eigen::Vector2d xd = x;
      xd[d] += kStep;
      Eigen::Vector2d fd;
      ImageFromNormalized(model, params.data(), xd.x(), xd.y(), &fd.x(),
                          &fd.y());
      J.col(d) = (fd - f) / kStep;
    }
    const Eigen::Vector2d dx = J.inverse() * r;
    x -= dx;
    if (dx.squaredNorm() < 1e-24) break;
  }
  return x;
}

std::vector<double> CameraParamsColmapFromOpenCv(CameraModelId model,
                                                 std::vector<double> params) {
  return ConvertPrincipalPoint(model, std::move(params),
                               &ColmapFromOpenCvCoordinate);
}

std::vector<double> CameraParamsOpenCvFromColmap(CameraModelId model,
                                                 std::vector<double> params) {
  return ConvertPrincipalPoint(model, std::move(params),
                               &OpenCvFromColmapCoordinate);
}

}  // namespace treemorph
