#include "semantic/trunk_slice.h"

#include <cmath>
#include <stdexcept>

namespace treemorph {

void TrunkSliceOptions::Check() const {
  ransac.Check();
  if (!(normal_radius_m > 0.0)) {
    throw std::invalid_argument(
        "TrunkSliceOptions.normal_radius_m must be > 0");
  }
  if (min_points < 9) {
    throw std::invalid_argument("TrunkSliceOptions.min_points must be >= 9");
  }
  CylinderRefineOptions r = refine;
  r.min_radius_m = ransac.min_radius_m;
  r.max_radius_m = ransac.max_radius_m;
  r.Check();
}

TrunkSliceResult FitTrunkSlice(const std::vector<Eigen::Vector3d>& points,
                               const TrunkSliceOptions& options) {
  options.Check();
  TrunkSliceResult result;
  result.num_points = static_cast<int>(points.size());
  if (result.num_points < options.min_points) return result;
  const std::vector<Eigen::Vector3d> normals =
      EstimateNormalsPca(points, options.normal_radius_m);
  const CylinderRansacResult rr =
      RansacCylinder(points, normals, options.ransac);
  if (!rr.success) {
    result.status = "ransac_failed";
    return result;
  }
  CylinderRefineOptions refine = options.refine;
  refine.min_radius_m = options.ransac.min_radius_m;
  refine.max_radius_m = options.ransac.max_radius_m;
  if (refine.max_distance_m > 0.0) {
    refine.max_distance_m = std::max(refine.max_distance_m,
                                     2.0 * options.ransac.inlier_threshold_m);
  }
  CylinderRefineReport report;
  Cylinder cyl = RefineCylinder(points, rr.cylinder, refine, &report);
  if (!report.converged) {
    result.status = "refine_failed";
    result.cylinder = rr.cylinder;
    return result;
  }
  cyl = RefineCylinder(points, cyl, refine, &report);
  result.cylinder = cyl;
  int inliers = 0;
  for (const auto& x : points) {
    if (std::abs(cyl.SignedDistance(x)) < options.ransac.inlier_threshold_m) {
      ++inliers;
    }
  }
  result.num_inliers = inliers;
  result.rms_distance_m = report.rms_distance_m;
  const double eps = 1e-6;
  if (cyl.radius <= refine.min_radius_m + eps ||
      cyl.radius >= refine.max_radius_m - eps) {
    result.status = "radius_out_of_range";
    return result;
  }
  result.status = "ok";
  return result;
}

}  // namespace treemorph
