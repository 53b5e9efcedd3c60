#pragma once

// The one place where the two pixel conventions meet.
//
// rig.json, LabelMe polygons and every image-space computation of the
// toolkit use the OpenCV convention: the centre of the top-left pixel is
// (0, 0). COLMAP's models, keypoints and camera principal points put it at
// (0.5, 0.5). Every conversion between the two goes through these functions.

#include <Eigen/Core>

namespace treemorph {

inline constexpr double kColmapPixelOffset = 0.5;

inline Eigen::Vector2d ColmapFromOpenCvPixel(const Eigen::Vector2d& x) {
  return x + Eigen::Vector2d::Constant(kColmapPixelOffset);
}

inline Eigen::Vector2d OpenCvFromColmapPixel(const Eigen::Vector2d& x) {
  return x - Eigen::Vector2d::Constant(kColmapPixelOffset);
}

inline double ColmapFromOpenCvCoordinate(double c) {
  return c + kColmapPixelOffset;
}
inline double OpenCvFromColmapCoordinate(double c) {
  return c - kColmapPixelOffset;
}

}  // namespace treemorph
