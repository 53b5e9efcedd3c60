#include "colmap_ext/trajectory_metrics.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace treemorph {

Sim3d AlignPoints(const std::vector<Eigen::Vector3d>& a,
                  const std::vector<Eigen::Vector3d>& b, bool with_scale) {
  if (a.size() != b.size()) {
    throw std::invalid_argument("AlignPoints: point counts differ");
  }
  if (a.size() < 3) {
    throw std::invalid_argument("AlignPoints: needs at least 3 points");
  }
  const double n = static_cast<double>(a.size());
  Eigen::Vector3d mean_a = Eigen::Vector3d::Zero(), mean_b = mean_a;
  for (size_t i = 0; i < a.size(); ++i) {
    mean_a += a[i];
    mean_b += b[i];
  }
  mean_a /= n;
  mean_b /= n;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  double var_a = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const Eigen::Vector3d da = a[i] - mean_a, db = b[i] - mean_b;
    cov += db * da.transpose();
    var_a += da.squaredNorm();
  }
  cov /= n;
  var_a /= n;
  if (!(var_a > 0)) {
    throw std::invalid_argument("AlignPoints: source points coincide");
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov,
                                        Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d s = Eigen::Matrix3d::Identity();
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0) {
    s(2, 2) = -1;
  }
  const Eigen::Matrix3d r = svd.matrixU() * s * svd.matrixV().transpose();
  Sim3d t;
  t.rotation = Eigen::Quaterniond(r);
  t.scale = with_scale
                ? (svd.singularValues().asDiagonal() * s).trace() / var_a
                : 1.0;
  t.translation = mean_b - t.scale * (r * mean_a);
  return t;
}

TrajectoryError ComputeTrajectoryError(
    const std::vector<Eigen::Vector3d>& estimate,
    const std::vector<Eigen::Vector3d>& truth, bool with_scale) {
  TrajectoryError e;
  e.num_poses = estimate.size();
  e.truth_from_estimate = AlignPoints(estimate, truth, with_scale);
  const Sim3d sim = AlignPoints(estimate, truth, true);
  e.scale_error_percent = 100.0 * (sim.scale - 1.0);
  double sum_sq = 0, sum = 0;
  for (size_t i = 0; i < estimate.size(); ++i) {
    const double d = (e.truth_from_estimate * estimate[i] - truth[i]).norm();
    sum_sq += d * d;
    sum += d;
    e.ate_max_m = std::max(e.ate_max_m, d);
  }
  e.ate_rms_m = std::sqrt(sum_sq / estimate.size());
  e.ate_mean_m = sum / estimate.size();
  return e;
}

}  // namespace treemorph
