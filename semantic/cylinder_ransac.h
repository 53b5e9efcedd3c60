#pragma once

// Robust cylinder estimation: RANSAC (MSAC scoring) with a minimal solver
// (semantic/cylinder.h) and radius limits, then a Ceres refinement of the
// point term of Eq. (4) with a robust loss. The 2D boundary-line terms of
// Eq. (4) are added by semantic/trunk_fit.h, which reuses these pieces.

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

#include "colmap_ext/geometry.h"

namespace treemorph {

enum class CylinderSolver { kTwoOrientedPoints, kNinePoints };

struct CylinderRansacOptions {
  CylinderSolver solver = CylinderSolver::kTwoOrientedPoints;
  // Radius limits (metres). Orchard trunks: 1.5-15 cm radius.
  double min_radius_m = 0.015;
  double max_radius_m = 0.15;
  // A point is an inlier when |distance to the surface| < this (metres).
  // Callers derive it from the depth noise (about 3 sigma).
  double inlier_threshold_m = 0.006;
  // When normals are given, an inlier's normal must also be within this
  // angle of the cylinder's surface normal at the point (degrees; <= 0 or
  // >= 90 turns the test off).
  double max_normal_angle_deg = 45.0;
  int min_iterations = 100;
  int max_iterations = 3000;
  double confidence = 0.999;
  // Minimum angle between the two sample normals of the two-point solver.
  double min_sample_normal_angle_deg = 10.0;
  unsigned int seed = 1;
  // Throws std::invalid_argument naming the bad field.
  void Check() const;
};

struct CylinderRansacResult {
  bool success = false;
  Cylinder cylinder;
  std::vector<char> inlier_mask;  // one per input point
  int num_inliers = 0;
  int num_iterations = 0;
  int num_valid_hypotheses = 0;  // samples that gave an admissible cylinder
};

// Optional extra gate for a hypothesis (e.g. consistency with the 2D trunk
// boundaries); return false to reject it.
using CylinderHypothesisGate = std::function<bool(const Cylinder&)>;

// RANSAC over `points` (metres, any frame). `normals` are unit surface
// normals (one per point) and are required by the two-point solver; the
// nine-point solver ignores them for sampling but still uses them for the
// inlier test when given.
CylinderRansacResult RansacCylinder(
    const std::vector<Eigen::Vector3d>& points,
    const std::vector<Eigen::Vector3d>& normals,
    const CylinderRansacOptions& options,
    const CylinderHypothesisGate& gate = nullptr);

struct CylinderRefineOptions {
  // Scale of the robust (Huber) loss on point distances, metres: about the
  // depth noise sigma.
  double loss_scale_m = 0.002;
  // Points further than this from the initial surface are left out of the
  // problem (metres; <= 0 keeps all).
  double max_distance_m = 0.02;
  double min_radius_m = 0.015;
  double max_radius_m = 0.15;
  int max_num_iterations = 100;
  void Check() const;
};

struct CylinderRefineReport {
  bool converged = false;
  int num_points = 0;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  double rms_distance_m = 0.0;  // over the points used
  std::string message;
};

// Minimises sum_p rho(e_d(X_p)^2) over axis (unit vector, sphere manifold),
// origin (2 dof in the plane through the initial origin perpendicular to
// the initial axis) and radius (bounded by the limits): the point term of
// Eq. (4) alone.
Cylinder RefineCylinder(const std::vector<Eigen::Vector3d>& points,
                        const Cylinder& initial,
                        const CylinderRefineOptions& options,
                        CylinderRefineReport* report = nullptr);

// Rounds of RefineCylinder with a gate that follows the residuals: each
// round fits the points within the current gate (Huber at half of it),
// then the next gate is 3 robust sigmas (1.4826 x the median absolute
// deviation about the upper median) of the distances within max_gate_m,
// clamped to [min_gate_m, max_gate_m]; the first round uses max_gate_m.
// Fails (ok = false) when a round fits fewer than min_points or does not
// converge, or fewer than 3 points lie within max_gate_m.
struct GatedRefineOptions {
  double min_radius_m = 0.015;
  double max_radius_m = 0.15;
  double min_gate_m = 0.004;
  double max_gate_m = 0.02;
  int min_points = 10;
  int rounds = 3;
  int max_num_iterations = 50;
};
struct GatedRefineResult {
  bool ok = false;
  Cylinder cylinder;
  double gate_m = 0;  // the gate after the last round
};
GatedRefineResult RefineCylinderGated(const std::vector<Eigen::Vector3d>& points,
                                      const Cylinder& initial,
                                      const GatedRefineOptions& options);

// Unit normals of an unorganised point cloud by PCA of the neighbours within
// `radius_m` (a hash grid; zero vector where fewer than `min_neighbors`).
// Orientation is arbitrary (the two-point solver does not need it).
std::vector<Eigen::Vector3d> EstimateNormalsPca(
    const std::vector<Eigen::Vector3d>& points, double radius_m,
    int min_neighbors = 8);

}  // namespace treemorph
