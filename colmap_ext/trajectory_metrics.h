#pragma once

// Trajectory accuracy against ground truth: absolute trajectory error (ATE)
// of camera centres after a rigid (SE(3)) or similarity (Sim(3)) alignment,
// closed form (Umeyama 1991). Used by the benchmarks of the single-side and
// merge stages: the metric claim is tested with SE(3), which cannot hide a
// scale error; Sim(3) gives the upper bound of what plain SfM achieves.

#include <string>
#include <vector>

#include "colmap_ext/geometry.h"

namespace treemorph {

// Least-squares b ~ T(a) over corresponding points (at least 3, not
// collinear). with_scale = false gives the rigid fit (scale 1).
// Throws std::invalid_argument on mismatched or too few points.
Sim3d AlignPoints(const std::vector<Eigen::Vector3d>& a,
                  const std::vector<Eigen::Vector3d>& b, bool with_scale);

struct TrajectoryError {
  size_t num_poses = 0;
  Sim3d truth_from_estimate;
  double ate_rms_m = 0;
  double ate_mean_m = 0;
  double ate_max_m = 0;
  // Scale error of the estimate in percent: 100 * (s - 1) where s is the
  // scale of the Sim(3) alignment (reported for both alignment kinds).
  double scale_error_percent = 0;
};

// Camera centres of the estimate against the truth, matched by index.
TrajectoryError ComputeTrajectoryError(
    const std::vector<Eigen::Vector3d>& estimate_centres,
    const std::vector<Eigen::Vector3d>& truth_centres, bool with_scale);

}  // namespace treemorph
