#include "semantic/ground_plane.h"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

#include "colmap_ext/error.h"
#include "semantic/ransac.h"

namespace treemorph {
namespace {

// Least-squares plane through points (PCA), normal on the prior's side.
Plane FitPlane(const std::vector<Eigen::Vector3d>& pts,
               const Eigen::Vector3d& up) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : pts) mean += p;
  mean /= static_cast<double>(pts.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : pts) cov += (p - mean) * (p - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Plane plane;
  plane.point = mean;
  plane.normal = eig.eigenvectors().col(0).normalized();
  if (plane.normal.dot(up) < 0.0) plane.normal = -plane.normal;
  return plane;
}

}  // namespace

const char* GroundPlaneStatusName(GroundPlaneStatus status) {
  switch (status) {
    case GroundPlaneStatus::kOk:
      return "ok";
    case GroundPlaneStatus::kTooFewPoints:
      return "too_few_points";
    case GroundPlaneStatus::kNoPlane:
      return "no_plane";
  }
  return "unknown";
}

void GroundPlaneOptions::Check() const {
  RequireOption(inlier_threshold_m > 0.0, "GroundPlaneOptions",
                "inlier_threshold_m", "must be > 0");
  RequireOption(max_axis_angle_deg > 0.0 && max_axis_angle_deg < 90.0,
                "GroundPlaneOptions", "max_axis_angle_deg",
                "must be in (0, 90)");
  RequireOption(boundary_threshold_m > 0.0, "GroundPlaneOptions",
                "boundary_threshold_m", "must be > 0");
  RequireOption(max_below_fraction >= 0.0 && max_below_fraction < 1.0,
                "GroundPlaneOptions", "max_below_fraction",
                "must be in [0, 1)");
  RequireOption(min_inliers >= 3, "GroundPlaneOptions", "min_inliers",
                "must be >= 3");
  RequireOption(min_iterations >= 1, "GroundPlaneOptions", "min_iterations",
                "must be >= 1");
  RequireOption(max_iterations >= min_iterations, "GroundPlaneOptions",
                "max_iterations", "must be >= min_iterations");
  RequireOption(confidence > 0.0 && confidence < 1.0, "GroundPlaneOptions",
                "confidence", "must be in (0, 1)");
}

GroundPlaneResult EstimateGroundPlane(
    const std::vector<Eigen::Vector3d>& points,
    const Eigen::Vector3d& axis_prior, const GroundPlaneOptions& options) {
  options.Check();
  if (!(axis_prior.norm() > 0.0) || !axis_prior.allFinite()) {
    throw std::invalid_argument("EstimateGroundPlane: axis_prior is zero");
  }
  const Eigen::Vector3d up = axis_prior.normalized();
  GroundPlaneResult result;
  result.boundary_threshold_m = options.boundary_threshold_m;
  const int n = static_cast<int>(points.size());
  if (n < std::max(3, options.min_inliers)) return result;
  const double cos_axis = std::cos(options.max_axis_angle_deg * M_PI / 180.0);
  const int max_below =
      static_cast<int>(std::floor(options.max_below_fraction * n));
  const double thr = options.inlier_threshold_m;

  // Admissible (conditions 1, 2) and its inlier count / points below.
  auto evaluate = [&](const Plane& plane, int* inliers, int* below) {
    if (options.use_axis_prior && plane.normal.dot(up) < cos_axis) {
      return false;
    }
    int in = 0, bl = 0;
    for (const auto& x : points) {
      const double d = plane.SignedDistance(x);
      if (std::abs(d) < thr) ++in;
      if (d < -options.boundary_threshold_m) ++bl;
    }
    *inliers = in;
    *below = bl;
    return !options.use_boundary_condition || bl <= max_below;
  };

  std::mt19937 rng(options.seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  RansacLoopOptions loop;
  loop.sample_size = 3;
  loop.min_iterations = options.min_iterations;
  loop.max_iterations = options.max_iterations;
  loop.confidence = options.confidence;
  const RansacLoopResult<Plane> ransac = RunRansacLoop<Plane>(
      loop, n,
      [&]() -> std::optional<Plane> {
        const int i = pick(rng), j = pick(rng), k = pick(rng);
        if (i == j || j == k || i == k) return std::nullopt;
        Eigen::Vector3d normal =
            (points[j] - points[i]).cross(points[k] - points[i]);
        if (!(normal.norm() > 1e-12)) return std::nullopt;
        Plane plane;
        plane.point = points[i];
        plane.normal = normal.normalized();
        if (plane.normal.dot(up) < 0.0) plane.normal = -plane.normal;
        return plane;
      },
      [&](const Plane& plane) -> std::optional<RansacScore> {
        int inliers = 0, below = 0;
        if (!evaluate(plane, &inliers, &below)) return std::nullopt;
        return RansacScore{-static_cast<double>(inliers), inliers};
      });
  const int best_inliers = ransac.best ? ransac.score.num_inliers : -1;
  const Plane best = ransac.best.value_or(Plane());
  result.num_iterations = ransac.num_iterations;
  if (best_inliers < options.min_inliers) {
    result.status = GroundPlaneStatus::kNoPlane;
    return result;
  }
  // Least-squares refit on the inliers (twice), kept only if still
  // admissible.
  Plane plane = best;
  for (int round = 0; round < 2; ++round) {
    std::vector<Eigen::Vector3d> in;
    for (const auto& x : points) {
      if (std::abs(plane.SignedDistance(x)) < thr) in.push_back(x);
    }
    if (static_cast<int>(in.size()) < options.min_inliers) break;
    const Plane refit = FitPlane(in, up);
    int inliers = 0, below = 0;
    if (!evaluate(refit, &inliers, &below)) break;
    plane = refit;
  }
  int inliers = 0, below = 0;
  evaluate(plane, &inliers, &below);
  double sum2 = 0.0;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const auto& x : points) {
    const double d = plane.SignedDistance(x);
    if (std::abs(d) < thr) {
      sum2 += d * d;
      centroid += x;
    }
  }
  if (inliers > 0) {
    plane.point = centroid / inliers;
    result.rms_distance_m = std::sqrt(sum2 / inliers);
  }
  result.plane = plane;
  result.num_inliers = inliers;
  result.num_below = below;
  result.status = GroundPlaneStatus::kOk;
  return result;
}

}  // namespace treemorph
