#pragma once

// COLMAP 3.8 camera models (ids 0-10), their parameter layouts and their
// projection functions, in the same form as COLMAP's camera_models.h: a
// templated ImgFromCam / CamFromImg per model so that Ceres cost functors can
// use them with autodiff.
//
// The functions are convention-agnostic: they map normalised camera
// coordinates to pixels using whatever principal point the params hold. A
// caller holding rig.json (OpenCV) params gets OpenCV pixels; one holding
// COLMAP model params gets COLMAP pixels. Convert params between the two only
// with CameraParamsColmapFromOpenCv / CameraParamsOpenCvFromColmap
// (pixel_convention of the principal point lives there and nowhere else).

#include <Eigen/Core>
#include <string>
#include <vector>

namespace treemorph {

enum class CameraModelId : int {
  kSimplePinhole = 0,
  kPinhole = 1,
  kSimpleRadial = 2,
  kRadial = 3,
  kOpenCv = 4,
  kOpenCvFisheye = 5,
  kFullOpenCv = 6,
  kFov = 7,
  kSimpleRadialFisheye = 8,
  kRadialFisheye = 9,
  kThinPrismFisheye = 10,
};

inline constexpr int kNumCameraModels = 11;

struct CameraModelInfo {
  CameraModelId id;
  const char* name;        // e.g. "PINHOLE"
  int num_params;          // e.g. 4
  const char* params_info; // e.g. "fx, fy, cx, cy"
  int focal_x_idx, focal_y_idx;  // equal for single-focal models
  int cx_idx, cy_idx;
};

// nullptr when the id / name is not one of COLMAP 3.8's models.
const CameraModelInfo* FindCameraModel(int model_id);
const CameraModelInfo* FindCameraModel(const std::string& name);

// An intrinsic camera: model, image size in pixels and parameters in
// COLMAP's order for that model.
struct CameraIntrinsics {
  CameraModelId model = CameraModelId::kPinhole;
  int width = 0;
  int height = 0;
  std::vector<double> params;

  const CameraModelInfo& info() const;
  double FocalX() const;
  double FocalY() const;
  double PrincipalX() const;
  double PrincipalY() const;
  // 3x3 calibration matrix (ignores distortion).
  Eigen::Matrix3d K() const;
  // Pixel of a point in the camera frame; false when z <= 0.
  bool ImageFromCamera(const Eigen::Vector3d& x_cam, Eigen::Vector2d* uv) const;
  // Point on the z = 1 plane seen at pixel uv (iterative undistortion).
  Eigen::Vector2d CameraFromImage(const Eigen::Vector2d& uv) const;
};

// Principal point conversion between rig.json (OpenCV, top-left pixel centre
// at 0,0) and COLMAP (0.5, 0.5). The only place camera params change
// convention. Throws std::invalid_argument for an unknown model or a wrong
// parameter count.
std::vector<double> CameraParamsColmapFromOpenCv(CameraModelId model,
                                                 std::vector<double> params);
std::vector<double> CameraParamsOpenCvFromColmap(CameraModelId model,
                                                 std::vector<double> params);

// Templated projection: normalised camera coordinates (u, v) = (x/z, y/z)
// to pixel (px, py), including the model's distortion. Defined in
// camera_models_impl.h so cost functors can instantiate it with ceres::Jet.
template <typename T>
void ImageFromNormalized(CameraModelId model, const T* params, T u, T v, T* px,
                         T* py);

}  // namespace treemorph

#include "colmap_ext/camera_models_impl.h"
