#pragma once

// Local ground plane (Sec. "Local Ground Plane"): a modified RANSAC whose
// degenerate condition uses the trunk axis n_d of the nearest annotated
// frame as a prior. A plane hypothesis is admissible only when
//  (1) its normal n_p is within `max_axis_angle_deg` of n_d, and
//  (2) it bounds the points from below along n_p: at most
//      `max_below_fraction` of all points lie more than t_s
//      (`boundary_threshold_m`) below it.
// Plain RANSAC (both conditions off) picks whatever plane holds the most
// points: a wall of leaves, a canopy layer or the trunk.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "colmap_ext/geometry.h"

namespace treemorph {

struct GroundPlaneOptions {
  double inlier_threshold_m = 0.02;
  bool use_axis_prior = true;  // condition (1)
  double max_axis_angle_deg = 25.0;
  bool use_boundary_condition = true;  // condition (2)
  double boundary_threshold_m = 0.05;  // t_s
  double max_below_fraction = 0.01;
  int min_inliers = 10;
  int min_iterations = 100;
  int max_iterations = 2000;
  double confidence = 0.999;
  unsigned int seed = 3;
  void Check() const;  // throws std::invalid_argument naming the field
};

enum class GroundPlaneStatus { kOk, kTooFewPoints, kNoPlane };
const char* GroundPlaneStatusName(GroundPlaneStatus status);

struct GroundPlaneResult {
  GroundPlaneStatus status = GroundPlaneStatus::kTooFewPoints;
  // normal points up (same side as the axis prior, towards the trunk);
  // point = centroid of the inliers.
  Plane plane;
  double boundary_threshold_m = 0.0;  // t_s used
  int num_inliers = 0;
  int num_below = 0;  // points more than t_s below the plane
  int num_iterations = 0;
  double rms_distance_m = 0.0;
};

// Estimates the local ground from `points` (metres, any frame) with the trunk
// axis prior `axis_prior` (any length > 0, pointing up along the trunk).
// Never throws for a failed estimate; throws std::invalid_argument for bad
// options or a zero prior.
GroundPlaneResult EstimateGroundPlane(
    const std::vector<Eigen::Vector3d>& points,
    const Eigen::Vector3d& axis_prior, const GroundPlaneOptions& options);

}  // namespace treemorph
