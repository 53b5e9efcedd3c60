#pragma once

// Cost functors of the semantic bundle adjustment, Eq. (9) of the paper
// (Sec. "Semantic Bundle Adjustment"):
//
//   J' = J + sum_s sum_c sum_{p in V(s,c)} rho(lambda_s E_b(s,c,p))
//   E_b(s,c,p) = phi_l([R_s|t_s] [R_c|t_c]^-1 Xbar_p, b_s)^2
//
// [R_c|t_c] is the camera's cam_from_world (COLMAP qvec w,x,y,z + tvec, the
// same blocks as depth_ba_cost_functions.h), so [R_c|t_c]^-1 Xbar_p is the
// annotated depth point in the world; [R_s|t_s] is the object's
// object_from_world (angle-axis + translation, Rodrigues as in the paper).
// With X = [x1, x2, x3] the point in the object frame:
//   phi_1 (cylinder, axis = object x axis, fixed radius r_s):
//       sqrt(x2^2 + x3^2) - r_s           (signed distance to the surface)
//   phi_0 (plane slab, normal = object z axis, fixed half-thickness t_s):
//       max(x3 - t_s, 0, -x3 - t_s)       (zero inside |x3| <= t_s)
// Each residual is sqrt(lambda_s) * phi (metres times sqrt(lambda_s)), so
// that Ceres' 0.5 r^2 is 0.5 lambda_s phi^2; the robust loss (Huber) is
// applied by the problem, not here.

#include <ceres/autodiff_cost_function.h>
#include <ceres/autodiff_manifold.h>
#include <ceres/manifold.h>
#include <ceres/rotation.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "colmap_ext/geometry.h"

namespace treemorph {

namespace internal {

// object_from_world * world_from_cam * x_cam for Xbar in camera coordinates.
template <typename T>
inline void ObjectFromCameraPoint(const T* qvec, const T* tvec,
                                  const T* object_aa, const T* object_t,
                                  const Eigen::Vector3d& x_cam, T* x_obj) {
  const T q_inv[4] = {qvec[0], -qvec[1], -qvec[2], -qvec[3]};
  const T d[3] = {T(x_cam.x()) - tvec[0], T(x_cam.y()) - tvec[1],
                  T(x_cam.z()) - tvec[2]};
  T x_world[3];
  ceres::UnitQuaternionRotatePoint(q_inv, d, x_world);
  ceres::AngleAxisRotatePoint(object_aa, x_world, x_obj);
  x_obj[0] += object_t[0];
  x_obj[1] += object_t[1];
  x_obj[2] += object_t[2];
}

}  // namespace internal

// phi_1 of Eq. (9): an annotated trunk point against the cylinder object.
// Parameter blocks: qvec (4), tvec (3) of the observing camera, object
// angle-axis (3), object translation (3). One residual.
class SemanticCylinderCost {
 public:
  SemanticCylinderCost(const Eigen::Vector3d& point_in_camera, double radius,
                       double lambda)
      : x_cam_(point_in_camera),
        radius_(radius),
        sqrt_lambda_(std::sqrt(lambda)) {}

  static ceres::CostFunction* Create(const Eigen::Vector3d& point_in_camera,
                                     double radius, double lambda) {
    return new ceres::AutoDiffCostFunction<SemanticCylinderCost, 1, 4, 3, 3, 3>(
        new SemanticCylinderCost(point_in_camera, radius, lambda));
  }

  template <typename T>
  bool operator()(const T* qvec, const T* tvec, const T* object_aa,
                  const T* object_t, T* residual) const {
    T x[3];
    internal::ObjectFromCameraPoint(qvec, tvec, object_aa, object_t, x_cam_, x);
    // The tiny constant keeps the derivative finite on the axis itself.
    const T rho = ceres::sqrt(x[1] * x[1] + x[2] * x[2] + T(1e-24));
    residual[0] = T(sqrt_lambda_) * (rho - T(radius_));
    return true;
  }

 private:
  Eigen::Vector3d x_cam_;
  double radius_;
  double sqrt_lambda_;
};

// phi_0 of Eq. (9): an annotated ground point against the plane slab.
// Same parameter blocks as SemanticCylinderCost. One residual.
class SemanticPlaneCost {
 public:
  SemanticPlaneCost(const Eigen::Vector3d& point_in_camera, double t_s,
                    double lambda)
      : x_cam_(point_in_camera), t_s_(t_s), sqrt_lambda_(std::sqrt(lambda)) {}

  static ceres::CostFunction* Create(const Eigen::Vector3d& point_in_camera,
                                     double t_s, double lambda) {
    return new ceres::AutoDiffCostFunction<SemanticPlaneCost, 1, 4, 3, 3, 3>(
        new SemanticPlaneCost(point_in_camera, t_s, lambda));
  }

  template <typename T>
  bool operator()(const T* qvec, const T* tvec, const T* object_aa,
                  const T* object_t, T* residual) const {
    T x[3];
    internal::ObjectFromCameraPoint(qvec, tvec, object_aa, object_t, x_cam_, x);
    T phi(0);
    if (x[2] > T(t_s_)) {
      phi = x[2] - T(t_s_);
    } else if (x[2] < T(-t_s_)) {
      phi = -x[2] - T(t_s_);
    }
    residual[0] = T(sqrt_lambda_) * phi;
    return true;
  }

 private:
  Eigen::Vector3d x_cam_;
  double t_s_;
  double sqrt_lambda_;
};

// Pre-alignment term of the semantic BA (an optimisation strategy, not part
// of Eq. (9); see semantic_ba.h): a point of a side's fitted trunk axis,
// given in the coordinates of an observing camera, against the object's
// axis (the object x axis). Residual (2) = sqrt(lambda) * (x2, x3), the
// perpendicular offset of the point from the object axis. Same parameter
// blocks as SemanticCylinderCost.
class SemanticAxisCost {
 public:
  SemanticAxisCost(const Eigen::Vector3d& axis_point_in_camera, double lambda)
      : x_cam_(axis_point_in_camera), sqrt_lambda_(std::sqrt(lambda)) {}

  static ceres::CostFunction* Create(
      const Eigen::Vector3d& axis_point_in_camera, double lambda) {
    return new ceres::AutoDiffCostFunction<SemanticAxisCost, 2, 4, 3, 3, 3>(
        new SemanticAxisCost(axis_point_in_camera, lambda));
  }

  template <typename T>
  bool operator()(const T* qvec, const T* tvec, const T* object_aa,
                  const T* object_t, T* residual) const {
    T x[3];
    internal::ObjectFromCameraPoint(qvec, tvec, object_aa, object_t, x_cam_, x);
    residual[0] = T(sqrt_lambda_) * x[1];
    residual[1] = T(sqrt_lambda_) * x[2];
    return true;
  }

 private:
  Eigen::Vector3d x_cam_;
  double sqrt_lambda_;
};

// The gauge of an object pose (see "Object gauge" in semantic_ba.h). phi_1
// does not change when the cylinder object turns about its own axis (the
// object x axis) together with its translation, or slides along it; phi_0
// (and the ground-height terms) do not change when the slab turns about its
// normal (the object z axis) or slides in its plane. Left free, these
// directions have a zero (in floating point: a tiny, either-signed)
// curvature, and once Levenberg-Marquardt's damping has become small the
// reduced camera system is singular: CHOLMOD reports "Matrix not positive
// definite", Ceres counts an invalid step, and five in a row end the solve
// in FAILURE. So the object pose moves on a manifold that leaves them out:
//   rotation (angle-axis block, 3 numbers, 2 degrees of freedom):
//     R' = Exp(d) R with d's component along the object's own axis held at
//     0 (d is in object coordinates: a perturbation applied on the left,
//     x_object = R x_world + t); the turn about the axis is then never
//     a step, while tilting the axis is;
//   translation (3 numbers): t is in object coordinates, so t[0] (the slide
//     along a cylinder's axis) or t[0], t[1] (the slide in a slab's plane)
//     are held constant (ceres::SubsetManifold).
// The cost is invariant along the removed directions, so the minima are the
// same; only the arbitrary part of the object pose no longer wanders.
// `own_axis`: 0 for a cylinder (its axis is the object x axis), 2 for a
// plane slab (its normal is the object z axis).
struct ObjectRotationPlus {
  int own_axis = 0;

  template <typename T>
  bool Plus(const T* aa, const T* delta, T* aa_plus_delta) const {
    T d[3];
    for (int i = 0, k = 0; i < 3; ++i) d[i] = i == own_axis ? T(0) : delta[k++];
    T q_d[4], q[4], q_new[4];
    ceres::AngleAxisToQuaternion(d, q_d);
    ceres::AngleAxisToQuaternion(aa, q);
    ceres::QuaternionProduct(q_d, q, q_new);
    ceres::QuaternionToAngleAxis(q_new, aa_plus_delta);
    return true;
  }

  template <typename T>
  bool Minus(const T* y, const T* x, T* y_minus_x) const {
    T q_y[4], q_x[4], q_d[4], d[3];
    ceres::AngleAxisToQuaternion(y, q_y);
    ceres::AngleAxisToQuaternion(x, q_x);
    const T q_x_inv[4] = {q_x[0], -q_x[1], -q_x[2], -q_x[3]};
    ceres::QuaternionProduct(q_y, q_x_inv, q_d);
    ceres::QuaternionToAngleAxis(q_d, d);
    for (int i = 0, k = 0; i < 3; ++i) {
      if (i != own_axis) y_minus_x[k++] = d[i];
    }
    return true;
  }
};

// New manifolds (owned by the caller / the Ceres problem) for the angle-axis
// and translation blocks of an object pose: `cylinder` true for a trunk
// (gauge about and along the object x axis), false for a ground slab (about
// the object z axis and in the object x-y plane).
inline ceres::Manifold* NewObjectRotationManifold(bool cylinder) {
  return new ceres::AutoDiffManifold<ObjectRotationPlus, 3, 2>(
      new ObjectRotationPlus{cylinder ? 0 : 2});
}
inline ceres::Manifold* NewObjectTranslationManifold(bool cylinder) {
  return new ceres::SubsetManifold(
      3, cylinder ? std::vector<int>{0} : std::vector<int>{0, 1});
}

// phi_1 and phi_0 on plain values (object frame), for tests and reports.
inline double CylinderLossPhi1(const Eigen::Vector3d& x_object, double radius) {
  return std::sqrt(x_object.y() * x_object.y() + x_object.z() * x_object.z()) -
         radius;
}
inline double PlaneLossPhi0(const Eigen::Vector3d& x_object, double t_s) {
  return std::max({x_object.z() - t_s, 0.0, -x_object.z() - t_s});
}

}  // namespace treemorph
