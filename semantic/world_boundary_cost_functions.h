#pragma once

// The 2D boundary-line terms of Eq. (4) and Eq. (8) for a trunk cylinder
// given in the WORLD frame and seen by a camera with a fixed pose
// cam_from_world: the cylinder is carried into the camera frame and the
// nearer of its two projected boundaries (the one whose interpretation
// plane normal is closer to the observed one) is compared with the observed
// line. Used by the multi-frame side fit (semantic/side_extraction.cc) and
// the two-sided trunk of Eq. (8) (morphology/two_sided_trunk.h).
//
// Parameter blocks as in trunk_cost_functions.h, but in the world frame:
//   axis[3]    axis direction (any length; normalised here),
//   offset[2]  origin = origin0 + offset[0] e1 + offset[1] e2,
//   radius[1]  metres.
// Evaluation fails (returns false) when the camera is inside the cylinder.

#include <ceres/ceres.h>

#include <Eigen/Core>
#include <array>

#include "colmap_ext/geometry.h"
#include "semantic/trunk_cost_functions.h"

namespace treemorph {

// The world-frame cylinder's boundary plane nearer to `observed` (unit
// normal, camera frame) as seen by the camera (rotation r, translation t of
// cam_from_world). False when the camera is inside the cylinder.
template <typename T>
bool NearerWorldCylinderBoundary(const Eigen::Matrix3d& r,
                                 const Eigen::Vector3d& t,
                                 const Eigen::Vector3d& origin0,
                                 const Eigen::Vector3d& e1,
                                 const Eigen::Vector3d& e2,
                                 const Eigen::Vector3d& observed,
                                 const T* axis, const T* offset,
                                 const T* radius, T* n_out) {
  T o_w[3];
  CylinderOriginFromOffset(origin0, e1, e2, offset, o_w);
  const T norm =
      ceres::sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
  T a[3], o[3];
  for (int i = 0; i < 3; ++i) {
    a[i] = T(0);
    o[i] = T(t(i));
    for (int k = 0; k < 3; ++k) {
      a[i] += T(r(i, k)) * axis[k] / norm;
      o[i] += T(r(i, k)) * o_w[k];
    }
  }
  return NearerCylinderBoundary(a, o, radius[0], observed, n_out);
}

// sqrt(lambda) (c_d l_hat - c l_hat_obs): the difference of the unit
// interpretation-plane normals, exactly as Eq. (8) writes E_l (3 residuals).
struct WorldCylinderBoundaryLineCost {
  WorldCylinderBoundaryLineCost(const Eigen::Vector3d& observed_plane_normal,
                                const Rigid3d& cam_from_world,
                                const Eigen::Vector3d& origin0,
                                const Eigen::Vector3d& e1,
                                const Eigen::Vector3d& e2, double sqrt_lambda)
      : observed_(observed_plane_normal.normalized()),
        r_(cam_from_world.RotationMatrix()),
        t_(cam_from_world.translation),
        origin0_(origin0),
        e1_(e1),
        e2_(e2),
        sqrt_lambda_(sqrt_lambda) {}

  template <typename T>
  bool operator()(const T* axis, const T* offset, const T* radius,
                  T* residual) const {
    T n[3];
    if (!NearerWorldCylinderBoundary(r_, t_, origin0_, e1_, e2_, observed_,
                                     axis, offset, radius, n)) {
      return false;
    }
    for (int i = 0; i < 3; ++i) {
      residual[i] = T(sqrt_lambda_) * (n[i] - T(observed_(i)));
    }
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& observed,
                                     const Rigid3d& cam_from_world,
                                     const Eigen::Vector3d& origin0,
                                     const Eigen::Vector3d& e1,
                                     const Eigen::Vector3d& e2,
                                     double sqrt_lambda) {
    return new ceres::AutoDiffCostFunction<WorldCylinderBoundaryLineCost, 3, 3,
                                           2, 1>(
        new WorldCylinderBoundaryLineCost(observed, cam_from_world, origin0, e1,
                                          e2, sqrt_lambda));
  }

 private:
  Eigen::Vector3d observed_;
  Eigen::Matrix3d r_;
  Eigen::Vector3d t_, origin0_, e1_, e2_;
  double sqrt_lambda_;
};

// sqrt(lambda) n_hat . b_hat for the two ends b of an observed segment: the
// angles (radians, ~ pixels / f) of the segment's ends from the nearer
// projected boundary plane (2 residuals). With the ends rather than the
// unit line normals, a short segment (a 6-10 cm band is 10-40 rows) carries
// little direction: its direction error is ~1 px / its length, which the
// normal difference would weigh like a position error of the whole line.
struct WorldCylinderBoundaryEndsCost {
  WorldCylinderBoundaryEndsCost(const Eigen::Vector3d& observed_plane_normal,
                                const std::array<Eigen::Vector3d, 2>& ends,
                                const Rigid3d& cam_from_world,
                                const Eigen::Vector3d& origin0,
                                const Eigen::Vector3d& e1,
                                const Eigen::Vector3d& e2, double sqrt_lambda)
      : observed_(observed_plane_normal.normalized()),
        end0_(ends[0].normalized()),
        end1_(ends[1].normalized()),
        r_(cam_from_world.RotationMatrix()),
        t_(cam_from_world.translation),
        origin0_(origin0),
        e1_(e1),
        e2_(e2),
        sqrt_lambda_(sqrt_lambda) {}

  template <typename T>
  bool operator()(const T* axis, const T* offset, const T* radius,
                  T* residual) const {
    T n[3];
    if (!NearerWorldCylinderBoundary(r_, t_, origin0_, e1_, e2_, observed_,
                                     axis, offset, radius, n)) {
      return false;
    }
    T s0 = T(0), s1 = T(0);
    for (int i = 0; i < 3; ++i) {
      s0 += n[i] * T(end0_(i));
      s1 += n[i] * T(end1_(i));
    }
    residual[0] = T(sqrt_lambda_) * s0;
    residual[1] = T(sqrt_lambda_) * s1;
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& observed,
                                     const std::array<Eigen::Vector3d, 2>& ends,
                                     const Rigid3d& cam_from_world,
                                     const Eigen::Vector3d& origin0,
                                     const Eigen::Vector3d& e1,
                                     const Eigen::Vector3d& e2,
                                     double sqrt_lambda) {
    return new ceres::AutoDiffCostFunction<WorldCylinderBoundaryEndsCost, 2, 3,
                                           2, 1>(
        new WorldCylinderBoundaryEndsCost(observed, ends, cam_from_world,
                                          origin0, e1, e2, sqrt_lambda));
  }

 private:
  Eigen::Vector3d observed_, end0_, end1_;
  Eigen::Matrix3d r_;
  Eigen::Vector3d t_, origin0_, e1_, e2_;
  double sqrt_lambda_;
};

}  // namespace treemorph
