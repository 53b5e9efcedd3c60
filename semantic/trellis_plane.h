#pragma once

// The trellis plane of one side (beyond the paper): the vertical plane of the
// trellis wires, which run along the whole row through every post at 0.75-
// 2.25 m. Both sides see the same wires over metres of row and more than a
// metre of height, so the plane's tilt about the row axis observes the two
// sides' relative roll, which the trunk bands (a few decimetres) and the
// local ground patches do not (issue: the relative roll).
//
// 1. Row frame from the side's trunks: x along the line through the trunk
//    points (total least squares), z the side's up made orthogonal to it,
//    y = z x x across the row.
// 2. Corridor: the depth points within corridor_half_width_m of the trunk
//    line across the row, min_height_m..max_height_m above it, along the
//    trunks' span plus beyond_ends_m.
// 3. Wire points: a point whose neighbours within neighbor_radius_m (at
//    least min_neighbors) spread along one line (largest covariance
//    eigenvalue at least min_linearity of the sum of the two largest) that
//    is within max_angle_deg of the row direction. Leaves, trunks, posts
//    and the ground fail this: a wire is the only long thin horizontal
//    thing along the row. Wires sag between posts, vertically, so their
//    points stay in the plane.
// 4. The plane across = a + b along + c height by iteratively reweighted
//    least squares (Huber, scale from the residuals' MAD), in the row
//    frame; c is the plane's tilt about the row axis in this side's frame,
//    b its yaw. Its normal's uncertainty (radians) from the fit: the
//    residual scale over the root sum of squared height and along offsets.
//
// The side's world frame throughout; metres.

#include <string>
#include <vector>

#include <Eigen/Core>

#include "colmap_ext/geometry.h"

namespace treemorph {

struct TrellisPlaneOptions {
  double corridor_half_width_m = 0.3;
  double min_height_m = 0.2;  // above the trunk points' line
  double max_height_m = 3.2;
  double beyond_ends_m = 1.0;
  double neighbor_radius_m = 0.06;
  int min_neighbors = 5;
  double min_linearity = 0.9;
  double max_angle_deg = 15.0;
  // A plane needs wire points spread over at least this share of the
  // trunks' span along the row and this much height (two wires).
  double min_along_coverage = 0.3;
  double min_height_span_m = 0.5;
  int min_wire_points = 200;
  double huber_sigmas = 2.0;  // Huber threshold, in residual scales
  // Throws std::invalid_argument naming the bad field.
  void Check() const;
};

struct TrellisPlane {
  bool found = false;
  std::string message;  // why not, when !found
  Plane plane;          // normal horizontal-ish, pointing +y (across)
  Eigen::Vector3d row_direction = Eigen::Vector3d::Zero();  // unit, x
  int num_corridor_points = 0;
  int num_wire_points = 0;
  double rms_m = 0;          // robust residual scale (MAD) across the plane
  double along_span_m = 0;   // of the wire points
  double height_span_m = 0;  // 5th to 95th percentile of their heights
  // Standard deviations of the normal's tilt about the row axis and of its
  // yaw (rotation about up), radians, from the fit.
  double tilt_sigma_rad = 0, yaw_sigma_rad = 0;
};

// `points`: the side's depth points (world frame); `up`: the side's up;
// `trunk_points`: one point per trunk on its axis (at least 2).
TrellisPlane DetectTrellisPlane(
    const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& up,
    const std::vector<Eigen::Vector3d>& trunk_points,
    const TrellisPlaneOptions& options);

}  // namespace treemorph
