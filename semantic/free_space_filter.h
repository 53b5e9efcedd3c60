#pragma once

// Free-space consistency of a fused cloud (the merged cloud of both sides,
// input of Sec. "Measuring Tree Morphology"). Not in the paper: its canopy
// hulls come from a LiDAR-like cloud. A depth camera that looks through the
// gaps of a crown sees the background behind it, and the mixed ("flying")
// pixels between the crown's far surface and that background survive the
// per-side TSDF refinement within a few centimetres of the crown. On the
// `default` synthetic row they sit 2-10 cm outside the crown's far side, as
// seen from the other side of the row, and inflate every convex hull by
// 10-30 %. The cameras of the *other* side see that surface directly: their
// rays pass through the spurious points to reach the leaves. So a point is
// tested against every view:
//   - violation: the view measured, at all pixels of a (2r+1)^2 window
//     around the point's projection, a depth farther than the point's depth
//     by more than the margin, i.e. the view saw through the point;
//   - support: the view measured the point's depth (within the margin) at
//     the projected pixel.
// A point is removed when violations >= min_violations and violations >
// max_violation_ratio * support (Merrell et al. 2007 call this a free-space
// violation in their stability-based fusion). The window makes a point at a
// silhouette safe: some pixel of the window sees the surface itself. Views
// are streamed (AddView), so memory is a float copy of the cloud (sorted,
// below) with its order and axis keys, and two counters per point.
// The points are ordered along their principal axis (the row), and a view
// visits only those whose coordinate on that axis lies within the view's
// frustum (up to max_depth_m), so the cost of a row grows with its length
// times the points per metre, not with points x views.

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "colmap_ext/geometry.h"
#include "semantic/tsdf.h"

namespace treemorph {

struct FreeSpaceFilterOptions {
  // A point counts as seen through when it is nearer than the measured depth
  // by more than margin_m + margin_per_m * depth (the depth noise grows with
  // depth); within that margin of the centre pixel's depth it is supported.
  double margin_m = 0.02;
  double margin_per_m = 0.01;
  // Half-width of the pixel window whose measured pixels must all be seen
  // through (0 = 1 pixel); unmeasured pixels do not count.
  int window_radius_px = 1;
  // Removal: violations >= min_violations and violations >
  // max_violation_ratio * support.
  int min_violations = 2;
  double max_violation_ratio = 1.0;
  // Depths outside this range are not measurements.
  double min_depth_m = 0.1;
  double max_depth_m = 6.0;
  int num_threads = 2;
  // Throws std::invalid_argument naming the bad field.
  void Check() const;
};

class FreeSpaceFilter {
 public:
  // Copies what it needs of `points` (the filter does not refer to them
  // afterwards); indices of Keep() and the counters follow their order.
  FreeSpaceFilter(const std::vector<Eigen::Vector3d>& points,
                  const FreeSpaceFilterOptions& options);

  // One view: CV_32F depth in metres (0 = none) of a camera with per-pixel
  // rays `rays`, posed by cam_from_world.
  void AddView(const CameraRays& rays, const Rigid3d& cam_from_world,
               const cv::Mat& depth_m);

  // Per point: kept (true) or removed as a free-space violation.
  std::vector<bool> Keep() const;
  // Per point (input order): views that saw through it / that measured it.
  std::vector<uint16_t> violations() const;
  std::vector<uint16_t> support() const;
  int num_views() const { return num_views_; }

 private:
  FreeSpaceFilterOptions options_;
  Eigen::Vector3d axis_ = Eigen::Vector3d::UnitX();
  // The points sorted along axis_ (a copy, so that a view reads them
  // sequentially), their input indices and coordinates on the axis; the
  // counters are in this order.
  std::vector<Eigen::Vector3f> sorted_;
  std::vector<uint32_t> order_;
  std::vector<double> keys_;
  std::vector<uint16_t> violations_, support_;
  int num_views_ = 0;
};

}  // namespace treemorph
