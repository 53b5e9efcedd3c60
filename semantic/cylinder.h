#pragma once

// Minimal cylinder solvers for the trunk RANSAC (Sec. "Trunk Cylinder").
//
// Two solvers are provided:
//  * CylinderFromNinePoints: the direct algorithm of Beder and Foerstner
//    (the paper's choice): the 9 points determine a general quadric
//    x^T A x + 2 b^T x + d = 0 linearly (null space of a 9 x 10 system),
//    which is then read as a cylinder (A ~ I - a a^T). Needs no normals, but
//    9 noisy points on a short arc of a thin trunk make the quadric badly
//    conditioned (see cylinder_test.cc, SolverRobustness).
//  * CylinderFromTwoOrientedPoints: 2 points with surface normals. The axis
//    is n1 x n2 (both normals are perpendicular to the axis); in the plane
//    perpendicular to the axis the two normal lines meet at the centre. With
//    normals from a depth image (a local plane fit) this is a 2-sample
//    solver, so RANSAC needs far fewer samples, and it is the default of the
//    trunk fit (it is at least as robust: SolverRobustness).
// Both return std::nullopt for a degenerate sample.

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "colmap_ext/geometry.h"

namespace treemorph {

// Cylinder through 9 points (exact for noise-free points of a cylinder in
// general position). `max_eigen_ratio` bounds the ratio of the two non-zero
// eigenvalues of A (1 for a perfect cylinder); `max_null_ratio` bounds
// |smallest eigenvalue| / |largest|. Samples beyond them are rejected.
std::optional<Cylinder> CylinderFromNinePoints(
    const std::vector<Eigen::Vector3d>& points, double max_eigen_ratio = 1.5,
    double max_null_ratio = 0.2);

// Cylinder from two points with unit outward (or inward) normals. Returns
// nullopt when the normals are (nearly) parallel (angle below
// `min_normal_angle_rad`) or the normal lines do not meet in front of both
// points consistently.
std::optional<Cylinder> CylinderFromTwoOrientedPoints(
    const Eigen::Vector3d& p1, const Eigen::Vector3d& n1,
    const Eigen::Vector3d& p2, const Eigen::Vector3d& n2,
    double min_normal_angle_rad = 0.05);

// The cylinder with `axis` made unit length and `point` moved along the axis
// to the foot of the perpendicular from `reference` (so that the point is the
// axis point nearest to the data, e.g. their centroid).
Cylinder CanonicalCylinder(const Cylinder& cylinder,
                           const Eigen::Vector3d& reference);

// Two unit vectors e1, e2 completing `axis` (unit) to a right-handed
// orthonormal basis (e1, e2, axis).
void OrthonormalBasis(const Eigen::Vector3d& axis, Eigen::Vector3d* e1,
                      Eigen::Vector3d* e2);

// Minimum and maximum of (x - point) . axis over the points: the height
// extent of a cylinder (bounding box of its inliers along the axis).
void AxialExtent(const Cylinder& cylinder,
                 const std::vector<Eigen::Vector3d>& points, double* min_s,
                 double* max_s);

// Algebraic (Kasa) least-squares circle through 2D points (a cylinder's
// cross-section): x^2 + y^2 + D x + E y + F = 0 solved on coordinates
// centred at the points' mean, so that points far from the origin are as
// well conditioned as near ones. False for fewer than 3 points or a
// degenerate (collinear) set.
bool FitCircleAlgebraic(const std::vector<Eigen::Vector2d>& points,
                        Eigen::Vector2d* centre, double* radius);

}  // namespace treemorph
