#pragma once

// Depth registered to the colour camera (what docs/row-format.md asks of a
// depth frame), from depth in the depth sensor's own frame: each depth pixel
// is back-projected with the depth intrinsics (undistorted where the model
// has distortion), moved into the colour frame by color_from_depth and
// projected with the colour intrinsics (distortion included). The pixel's
// footprint (its four corners at the same depth) is splatted onto the
// colour pixels whose centres it covers, so that a colour image of finer
// resolution than the depth gets no pinholes between projected samples; where
// several depth pixels land on one colour pixel the nearest wins (z-buffer).
// Footprints are grown by 0.15 colour pixels so that neighbours on one
// smooth surface (each splatted at its own depth) leave no slivers between
// them.
// No hole filling: colour pixels that no depth pixel covers stay 0.
//
// Values stay 16-bit in the depth's units: the output is
// round(z_color / depth_scale) with z_color the distance along the colour
// camera's optical axis; 0 where nothing landed or beyond 65535 units.

#include <opencv2/core.hpp>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/geometry.h"

namespace treemorph::recording {

struct DepthRegistrationOptions {
  // Splat each depth pixel's footprint (true) or only its centre (false).
  bool splat_footprint = true;
  void Check() const {}
};

class DepthRegistration {
 public:
  // Precomputes the depth pixels' rays (the undistortion is iterative).
  // Throws std::invalid_argument for a non-positive depth_scale or a
  // camera without a size.
  DepthRegistration(const CameraIntrinsics& depth_camera,
                    const CameraIntrinsics& color_camera,
                    const Rigid3d& color_from_depth, double depth_scale,
                    const DepthRegistrationOptions& options = {});

  // depth: CV_16UC1 of the depth camera's size (throws std::invalid_argument
  // otherwise). Returns CV_16UC1 of the colour camera's size.
  cv::Mat Register(const cv::Mat& depth) const;

 private:
  CameraIntrinsics depth_, color_;
  Eigen::Matrix3d R_;
  Eigen::Vector3d t_;
  double scale_;
  DepthRegistrationOptions options_;
  // Per depth pixel: the ray (x/z, y/z) of the centre and of the corners
  // (u -/+ 0.5, v -/+ 0.5); corners are shared between neighbours, so
  // (W+1) x (H+1) of them.
  std::vector<Eigen::Vector2f> center_rays_, corner_rays_;
};

}  // namespace treemorph::recording
