#include "semantic/cylinder_ransac.h"

#include "colmap_ext/statistics.h"

#include <ceres/ceres.h>
#include <ceres/sphere_manifold.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <unordered_map>

#include "colmap_ext/error.h"
#include "semantic/cylinder.h"
#include "semantic/trunk_cost_functions.h"
#include "semantic/ransac.h"

namespace treemorph {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

}  // namespace

void CylinderRansacOptions::Check() const {
  RequireOption(min_radius_m > 0.0, "CylinderRansacOptions", "min_radius_m",
                "must be > 0");
  RequireOption(max_radius_m > min_radius_m, "CylinderRansacOptions",
                "max_radius_m", "must be > min_radius_m");
  RequireOption(inlier_threshold_m > 0.0, "CylinderRansacOptions",
                "inlier_threshold_m", "must be > 0");
  RequireOption(min_iterations >= 1, "CylinderRansacOptions", "min_iterations",
                "must be >= 1");
  RequireOption(max_iterations >= min_iterations, "CylinderRansacOptions",
                "max_iterations", "must be >= min_iterations");
  RequireOption(confidence > 0.0 && confidence < 1.0, "CylinderRansacOptions",
                "confidence", "must be in (0, 1)");
  RequireOption(
      min_sample_normal_angle_deg >= 0.0 && min_sample_normal_angle_deg < 90.0,
      "CylinderRansacOptions", "min_sample_normal_angle_deg",
      "must be in [0, 90)");
}

void CylinderRefineOptions::Check() const {
  RequireOption(loss_scale_m > 0.0, "CylinderRefineOptions", "loss_scale_m",
                "must be > 0");
  RequireOption(min_radius_m > 0.0, "CylinderRefineOptions", "min_radius_m",
                "must be > 0");
  RequireOption(max_radius_m > min_radius_m, "CylinderRefineOptions",
                "max_radius_m", "must be > min_radius_m");
  RequireOption(max_num_iterations >= 1, "CylinderRefineOptions",
                "max_num_iterations", "must be >= 1");
}

CylinderRansacResult RansacCylinder(const std::vector<Eigen::Vector3d>& points,
                                    const std::vector<Eigen::Vector3d>& normals,
                                    const CylinderRansacOptions& options,
                                    const CylinderHypothesisGate& gate) {
  options.Check();
  const bool two_point = options.solver == CylinderSolver::kTwoOrientedPoints;
  if (!normals.empty() && normals.size() != points.size()) {
    throw std::invalid_argument(
        "RansacCylinder: normals must be empty or one per point");
  }
  if (two_point && normals.empty()) {
    throw std::invalid_argument(
        "RansacCylinder: the two-point solver needs normals");
  }
  CylinderRansacResult result;
  const int sample_size = two_point ? 2 : 9;
  const int n = static_cast<int>(points.size());
  result.inlier_mask.assign(points.size(), 0);
  if (n < sample_size) return result;

  // Candidates for sampling: points with a valid normal (two-point solver).
  std::vector<int> candidates;
  candidates.reserve(n);
  for (int i = 0; i < n; ++i) {
    if (!two_point || normals[i].squaredNorm() > 0.5) candidates.push_back(i);
  }
  if (static_cast<int>(candidates.size()) < sample_size) return result;

  const bool use_normals = !normals.empty() &&
                           options.max_normal_angle_deg > 0.0 &&
                           options.max_normal_angle_deg < 90.0;
  const double cos_normal = std::cos(options.max_normal_angle_deg * kDegToRad);
  const double thr2 = options.inlier_threshold_m * options.inlier_threshold_m;

  // MSAC cost of a model and its inlier count.
  auto score = [&](const Cylinder& c, int* inliers) {
    double cost = 0.0;
    int count = 0;
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d d = points[i] - c.point;
      const Eigen::Vector3d radial = d - d.dot(c.axis) * c.axis;
      const double rn = radial.norm();
      const double e = rn - c.radius;
      double e2 = e * e;
      if (e2 < thr2 && use_normals && normals[i].squaredNorm() > 0.5 &&
          std::abs(normals[i].dot(radial)) < cos_normal * rn) {
        e2 = thr2;
      }
      if (e2 < thr2) {
        ++count;
        cost += e2;
      } else {
        cost += thr2;
      }
    }
    *inliers = count;
    return cost;
  };

  std::mt19937 rng(options.seed);
  std::uniform_int_distribution<int> pick(
      0, static_cast<int>(candidates.size()) - 1);
  const double min_sample_angle =
      options.min_sample_normal_angle_deg * kDegToRad;

  RansacLoopOptions loop;
  loop.sample_size = sample_size;
  loop.min_iterations = options.min_iterations;
  loop.max_iterations = options.max_iterations;
  loop.confidence = options.confidence;
  std::vector<Eigen::Vector3d> sample(9);
  const RansacLoopResult<Cylinder> ransac = RunRansacLoop<Cylinder>(
      loop, n,
      [&]() -> std::optional<Cylinder> {
        if (two_point) {
          const int i = candidates[pick(rng)];
          const int j = candidates[pick(rng)];
          if (i == j) return std::nullopt;
          return CylinderFromTwoOrientedPoints(
              points[i], normals[i], points[j], normals[j], min_sample_angle);
        }
        std::vector<int> idx;
        while (static_cast<int>(idx.size()) < 9) {
          const int k = candidates[pick(rng)];
          if (std::find(idx.begin(), idx.end(), k) == idx.end())
            idx.push_back(k);
        }
        for (int k = 0; k < 9; ++k) sample[k] = points[idx[k]];
        return CylinderFromNinePoints(sample);
      },
      [&](const Cylinder& c) -> std::optional<RansacScore> {
        if (c.radius < options.min_radius_m || c.radius > options.max_radius_m)
          return std::nullopt;
        if (gate && !gate(c)) return std::nullopt;
        ++result.num_valid_hypotheses;
        RansacScore s;
        s.cost = score(c, &s.num_inliers);
        return s;
      });
  const int best_inliers = ransac.score.num_inliers;
  const Cylinder best = ransac.best.value_or(Cylinder());
  result.num_iterations = ransac.num_iterations;
  if (best_inliers < sample_size) return result;
  result.success = true;
  result.cylinder = best;
  result.num_inliers = 0;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d d = points[i] - best.point;
    const Eigen::Vector3d radial = d - d.dot(best.axis) * best.axis;
    const double rn = radial.norm();
    bool in = std::abs(rn - best.radius) < options.inlier_threshold_m;
    if (in && use_normals && normals[i].squaredNorm() > 0.5 &&
        std::abs(normals[i].dot(radial)) < cos_normal * rn) {
      in = false;
    }
    result.inlier_mask[i] = in ? 1 : 0;
    result.num_inliers += in ? 1 : 0;
  }
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    if (result.inlier_mask[i]) centroid += points[i];
  }
  if (result.num_inliers > 0) {
    result.cylinder = CanonicalCylinder(best, centroid / result.num_inliers);
  }
  return result;
}

Cylinder RefineCylinder(const std::vector<Eigen::Vector3d>& points,
                        const Cylinder& initial,
                        const CylinderRefineOptions& options,
                        CylinderRefineReport* report) {
  options.Check();
  Eigen::Vector3d e1, e2;
  OrthonormalBasis(initial.axis, &e1, &e2);
  double axis[3] = {initial.axis.x(), initial.axis.y(), initial.axis.z()};
  double offset[2] = {0.0, 0.0};
  double radius =
      std::clamp(initial.radius, options.min_radius_m, options.max_radius_m);
  const Eigen::Vector3d origin0 = initial.point;

  ceres::Problem problem;
  std::vector<Eigen::Vector3d> used;
  for (const auto& x : points) {
    if (options.max_distance_m > 0.0 &&
        std::abs(initial.SignedDistance(x)) > options.max_distance_m) {
      continue;
    }
    used.push_back(x);
    problem.AddResidualBlock(
        CylinderPointDistanceCost::Create(x, origin0, e1, e2),
        new ceres::HuberLoss(options.loss_scale_m), axis, offset, &radius);
  }
  CylinderRefineReport local;
  local.num_points = static_cast<int>(used.size());
  Cylinder out = initial;
  if (used.size() >= 5) {
    problem.SetManifold(axis, new ceres::SphereManifold<3>());
    problem.SetParameterLowerBound(&radius, 0, options.min_radius_m);
    problem.SetParameterUpperBound(&radius, 0, options.max_radius_m);
    ceres::Solver::Options solver_options;
    solver_options.linear_solver_type = ceres::DENSE_QR;
    solver_options.max_num_iterations = options.max_num_iterations;
    solver_options.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, &problem, &summary);
    local.converged = summary.IsSolutionUsable();
    local.initial_cost = summary.initial_cost;
    local.final_cost = summary.final_cost;
    local.message = summary.message;
    if (local.converged) {
      out.axis = Eigen::Vector3d(axis[0], axis[1], axis[2]).normalized();
      out.point = origin0 + offset[0] * e1 + offset[1] * e2;
      out.radius = radius;
    }
  } else {
    local.message = "too few points near the initial cylinder";
  }
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  double sum2 = 0.0;
  for (const auto& x : used) {
    centroid += x;
    const double e = out.SignedDistance(x);
    sum2 += e * e;
  }
  if (!used.empty()) {
    out = CanonicalCylinder(out, centroid / static_cast<double>(used.size()));
    local.rms_distance_m = std::sqrt(sum2 / used.size());
  }
  if (report) *report = local;
  return out;
}

std::vector<Eigen::Vector3d> EstimateNormalsPca(
    const std::vector<Eigen::Vector3d>& points, double radius_m,
    int min_neighbors) {
  if (!(radius_m > 0.0)) {
    throw std::invalid_argument("EstimateNormalsPca: radius_m must be > 0");
  }
  auto key = [&](const Eigen::Vector3d& p, int dx, int dy, int dz) {
    const int64_t x = static_cast<int64_t>(std::floor(p.x() / radius_m)) + dx;
    const int64_t y = static_cast<int64_t>(std::floor(p.y() / radius_m)) + dy;
    const int64_t z = static_cast<int64_t>(std::floor(p.z() / radius_m)) + dz;
    return (x * 73856093) ^ (y * 19349663) ^ (z * 83492791);
  };
  std::unordered_map<int64_t, std::vector<int>> grid;
  for (size_t i = 0; i < points.size(); ++i) {
    grid[key(points[i], 0, 0, 0)].push_back(static_cast<int>(i));
  }
  const double r2 = radius_m * radius_m;
  std::vector<Eigen::Vector3d> normals(points.size(), Eigen::Vector3d::Zero());
  for (size_t i = 0; i < points.size(); ++i) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    Eigen::Matrix3d second = Eigen::Matrix3d::Zero();
    int count = 0;
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          auto found = grid.find(key(points[i], dx, dy, dz));
          if (found == grid.end()) continue;
          for (int j : found->second) {
            const Eigen::Vector3d d = points[j] - points[i];
            if (d.squaredNorm() > r2) continue;
            mean += d;
            second += d * d.transpose();
            ++count;
          }
        }
      }
    }
    if (count < min_neighbors) continue;
    mean /= count;
    const Eigen::Matrix3d cov = second / count - mean * mean.transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    normals[i] = eig.eigenvectors().col(0).normalized();
  }
  return normals;
}

GatedRefineResult RefineCylinderGated(const std::vector<Eigen::Vector3d>& pts,
                                      const Cylinder& initial,
                                      const GatedRefineOptions& o) {
  GatedRefineResult out;
  Cylinder cur = initial;
  double gate = o.max_gate_m;
  for (int round = 0; round < o.rounds; ++round) {
    CylinderRefineOptions ro;
    ro.loss_scale_m = gate / 2;
    ro.max_distance_m = gate;
    ro.min_radius_m = o.min_radius_m;
    ro.max_radius_m = o.max_radius_m;
    ro.max_num_iterations = o.max_num_iterations;
    CylinderRefineReport rep;
    const Cylinder next = RefineCylinder(pts, cur, ro, &rep);
    if (rep.num_points < o.min_points || !rep.converged) return out;
    cur = next;
    std::vector<double> r;
    for (const auto& x : pts) {
      const double d = cur.SignedDistance(x);
      if (std::abs(d) <= o.max_gate_m) r.push_back(d);
    }
    if (r.size() < 3) return out;
    const double med = UpperMedian(r);
    for (double& v : r) v = std::abs(v - med);
    gate = std::clamp(3.0 * 1.4826 * UpperMedian(r), o.min_gate_m,
                      o.max_gate_m);
  }
  out.cylinder = cur;
  out.gate_m = gate;
  out.ok = true;
  return out;
}

}  // namespace treemorph
