#pragma once

// A cylinder fitted to an unorganised trunk slice (e.g. LiDAR points around
// breast height): PCA normals, RANSAC with the two-point solver
// (cylinder_ransac.h) and the robust Ceres refinement of the point term of
// Eq. (4) (no 2D terms: there is no image).

#include <string>
#include <vector>

#include "semantic/cylinder_ransac.h"

namespace treemorph {

struct TrunkSliceOptions {
  CylinderRansacOptions ransac;   // radius limits: orchard defaults
  CylinderRefineOptions refine;   // radius limits copied from ransac
  double normal_radius_m = 0.03;  // PCA neighbourhood
  int min_points = 50;
  void Check() const;
};

struct TrunkSliceResult {
  std::string status = "too_few_points";  // ok, too_few_points,
                                          // ransac_failed, refine_failed,
                                          // radius_out_of_range
  Cylinder cylinder;
  int num_points = 0;
  int num_inliers = 0;
  double rms_distance_m = 0.0;
};

TrunkSliceResult FitTrunkSlice(const std::vector<Eigen::Vector3d>& points,
                               const TrunkSliceOptions& options);

}  // namespace treemorph
