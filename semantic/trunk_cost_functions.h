#pragma once

// Ceres cost functors of the trunk cylinder objective, Eq. (4):
//   sum_p e_d^2(X_p, d) + lambda (|l_alpha - l_a|^2 + |l_beta - l_b|^2).
//
// Parameter blocks shared by both functors (all in the camera frame c):
//   axis[3]    unit axis direction n_d (ceres::SphereManifold<3>),
//   offset[2]  origin O_d = origin0 + offset[0] e1 + offset[1] e2, i.e. the
//              origin moves in the plane through origin0 perpendicular to
//              the initial axis (minimal: 2 dof for a line's position),
//   radius[1]  r_d, metres.
//
// Lines are represented as the unit normal of their interpretation plane:
// the plane through the camera centre that projects onto the image line.
// For an image line l_px (homogeneous, pixels) this is normalize(K^T l_px),
// i.e. the homogeneous line in normalised camera coordinates scaled to unit
// length (the paper's "normalized unit vectors"). The difference of two
// such unit normals is (for small angles) the angle between the planes, in
// radians; 1 px at the image centre is about 1 / f radians. Normals are
// oriented so that the inside of the trunk (the axis) is on the positive
// side.

#include <ceres/ceres.h>

#include <Eigen/Core>
#include <cmath>

namespace treemorph {

// The origin of the cylinder from the minimal offset parametrisation.
template <typename T>
void CylinderOriginFromOffset(const Eigen::Vector3d& origin0,
                              const Eigen::Vector3d& e1,
                              const Eigen::Vector3d& e2, const T* offset,
                              T* origin) {
  for (int i = 0; i < 3; ++i) {
    origin[i] = T(origin0(i)) + offset[0] * T(e1(i)) + offset[1] * T(e2(i));
  }
}

// e_d: distance of a 3D point to the cylinder surface (signed: positive
// outside), metres.
struct CylinderPointDistanceCost {
  CylinderPointDistanceCost(const Eigen::Vector3d& point,
                            const Eigen::Vector3d& origin0,
                            const Eigen::Vector3d& e1,
                            const Eigen::Vector3d& e2, double weight = 1.0)
      : point_(point), origin0_(origin0), e1_(e1), e2_(e2), weight_(weight) {}

  template <typename T>
  bool operator()(const T* axis, const T* offset, const T* radius,
                  T* residual) const {
    return Evaluate(axis, offset, radius, T(0), residual);
  }

  // The same with the point moved by dx along the camera x axis.
  template <typename T>
  bool Evaluate(const T* axis, const T* offset, const T* radius, const T& dx,
                T* residual) const {
    T o[3];
    CylinderOriginFromOffset(origin0_, e1_, e2_, offset, o);
    const T norm =
        ceres::sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
    const T a[3] = {axis[0] / norm, axis[1] / norm, axis[2] / norm};
    T d[3];
    for (int i = 0; i < 3; ++i) d[i] = T(point_(i)) - o[i];
    d[0] += dx;
    const T s = d[0] * a[0] + d[1] * a[1] + d[2] * a[2];
    T q2 = T(0);
    for (int i = 0; i < 3; ++i) {
      const T qi = d[i] - s * a[i];
      q2 += qi * qi;
    }
    // sqrt has an infinite derivative at 0; a point on the axis is far from
    // any sensible cylinder, so a tiny floor is harmless.
    const T dist = ceres::sqrt(q2 + T(1e-18));
    residual[0] = T(weight_) * (dist - radius[0]);
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& point,
                                     const Eigen::Vector3d& origin0,
                                     const Eigen::Vector3d& e1,
                                     const Eigen::Vector3d& e2,
                                     double weight = 1.0) {
    return new ceres::AutoDiffCostFunction<CylinderPointDistanceCost, 1, 3, 2,
                                           1>(
        new CylinderPointDistanceCost(point, origin0, e1, e2, weight));
  }

 private:
  Eigen::Vector3d point_, origin0_, e1_, e2_;
  double weight_;
};

// e_d of a depth point whose registration to the colour image is off by
// `shift[0]` pixels along the image rows: the point is moved to
// X + z shift / fx (1, 0, 0) before its distance to the cylinder is taken.
// The shift is a nuisance parameter of the 2D-constrained fit (RGB-D
// cameras register depth to colour only to a few pixels); it is observable
// only together with the boundary lines.
struct CylinderShiftedPointDistanceCost {
  CylinderShiftedPointDistanceCost(const Eigen::Vector3d& point, double fx,
                                   const Eigen::Vector3d& origin0,
                                   const Eigen::Vector3d& e1,
                                   const Eigen::Vector3d& e2, double weight)
      : point_(point), fx_(fx), inner_(point, origin0, e1, e2, weight) {}

  template <typename T>
  bool operator()(const T* axis, const T* offset, const T* radius,
                  const T* shift, T* residual) const {
    const T dx = shift[0] * T(point_.z() / fx_);
    return inner_.Evaluate(axis, offset, radius, dx, residual);
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& point, double fx,
                                     const Eigen::Vector3d& origin0,
                                     const Eigen::Vector3d& e1,
                                     const Eigen::Vector3d& e2, double weight) {
    return new ceres::AutoDiffCostFunction<CylinderShiftedPointDistanceCost, 1,
                                           3, 2, 1, 1>(
        new CylinderShiftedPointDistanceCost(point, fx, origin0, e1, e2,
                                             weight));
  }

 private:
  Eigen::Vector3d point_;
  double fx_;
  CylinderPointDistanceCost inner_;
};

// The two contour generators of a cylinder seen from the camera centre (the
// origin of the camera frame): unit normals of the two tangent planes
// through the centre, oriented with the axis on the positive side. Returns
// false when the centre is inside the cylinder (distance <= radius).
template <typename T>
bool CylinderBoundaryPlanes(const T* axis_unit, const T* origin,
                            const T& radius, T* n_plus, T* n_minus) {
  const T* a = axis_unit;
  const T s = origin[0] * a[0] + origin[1] * a[1] + origin[2] * a[2];
  T f[3];  // foot of the perpendicular from the camera centre on the axis
  for (int i = 0; i < 3; ++i) f[i] = origin[i] - s * a[i];
  const T dist2 = f[0] * f[0] + f[1] * f[1] + f[2] * f[2];
  if (!(dist2 > radius * radius)) return false;
  const T dist = ceres::sqrt(dist2);
  T u[3];  // unit, from the axis towards the camera
  for (int i = 0; i < 3; ++i) u[i] = -f[i] / dist;
  const T v[3] = {a[1] * u[2] - a[2] * u[1], a[2] * u[0] - a[0] * u[2],
                  a[0] * u[1] - a[1] * u[0]};
  const T rho = radius / dist;
  const T sigma = ceres::sqrt(T(1) - rho * rho);
  for (int sign = 0; sign < 2; ++sign) {
    const T sv = sign == 0 ? sigma : -sigma;
    T p[3];  // tangent point in the cross-section through the centre
    for (int i = 0; i < 3; ++i) p[i] = f[i] + radius * (rho * u[i] + sv * v[i]);
    T n[3] = {a[1] * p[2] - a[2] * p[1], a[2] * p[0] - a[0] * p[2],
              a[0] * p[1] - a[1] * p[0]};
    const T nn = ceres::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    T dot = T(0);
    for (int i = 0; i < 3; ++i) {
      n[i] /= nn;
      dot += n[i] * f[i];
    }
    T* out = sign == 0 ? n_plus : n_minus;
    for (int i = 0; i < 3; ++i) out[i] = dot < T(0) ? -n[i] : n[i];
  }
  return true;
}

// The one of the cylinder's two boundary planes (CylinderBoundaryPlanes)
// whose unit normal is closer to `observed` (camera frame): the boundary an
// observed line is compared with. False when the camera is inside.
template <typename T>
bool NearerCylinderBoundary(const T* axis_unit, const T* origin,
                            const T& radius, const Eigen::Vector3d& observed,
                            T* n_out) {
  T np[3], nm[3];
  if (!CylinderBoundaryPlanes(axis_unit, origin, radius, np, nm)) return false;
  T dp = T(0), dm = T(0);
  for (int i = 0; i < 3; ++i) {
    dp += np[i] * T(observed(i));
    dm += nm[i] * T(observed(i));
  }
  const T* n = dp > dm ? np : nm;
  for (int i = 0; i < 3; ++i) n_out[i] = n[i];
  return true;
}

// sqrt(lambda) (l_hat_cylinder - l_hat_observed): the 2D term of Eq. (4) for
// one observed trunk boundary. Of the cylinder's two boundaries the one
// closer to the observed line is used (l_alpha for l_a, l_beta for l_b).
struct CylinderBoundaryLineCost {
  CylinderBoundaryLineCost(const Eigen::Vector3d& observed_plane_normal,
                           const Eigen::Vector3d& origin0,
                           const Eigen::Vector3d& e1, const Eigen::Vector3d& e2,
                           double sqrt_lambda)
      : observed_(observed_plane_normal.normalized()),
        origin0_(origin0),
        e1_(e1),
        e2_(e2),
        sqrt_lambda_(sqrt_lambda) {}

  template <typename T>
  bool operator()(const T* axis, const T* offset, const T* radius,
                  T* residual) const {
    T o[3];
    CylinderOriginFromOffset(origin0_, e1_, e2_, offset, o);
    const T norm =
        ceres::sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
    const T a[3] = {axis[0] / norm, axis[1] / norm, axis[2] / norm};
    T n[3];
    if (!NearerCylinderBoundary(a, o, radius[0], observed_, n)) return false;
    for (int i = 0; i < 3; ++i) {
      residual[i] = T(sqrt_lambda_) * (n[i] - T(observed_(i)));
    }
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& observed,
                                     const Eigen::Vector3d& origin0,
                                     const Eigen::Vector3d& e1,
                                     const Eigen::Vector3d& e2,
                                     double sqrt_lambda) {
    return new ceres::AutoDiffCostFunction<CylinderBoundaryLineCost, 3, 3, 2,
                                           1>(
        new CylinderBoundaryLineCost(observed, origin0, e1, e2, sqrt_lambda));
  }

 private:
  Eigen::Vector3d observed_, origin0_, e1_, e2_;
  double sqrt_lambda_;
};

// The 2D term of Eq. (4) for one observed trunk boundary SEGMENT, as
// point-to-line distances in pixels: the signed distances of two points q+-
// of the observed segment to the projected cylinder boundary (the one
// closer to the observed line, l_alpha for l_a, l_beta for l_b), times
// `weight`. The points are the two-point Gauss-Legendre nodes of the
// segment, q+- = m +- (e - s) / (2 sqrt(3)) for ends s, e and middle m:
// since the distance is linear along the segment,
//   (d(q+)^2 + d(q-)^2) / 2 = mean over the segment of d^2
// exactly, i.e. the term equals the squared distance of the whole observed
// segment (all its edge pixels) to the projected boundary. Its position
// and its direction are weighted as the edge pixels along the segment
// determine them: the direction of a segment of length L is known only to
// about sqrt(3) * 2 sigma / L, not to sigma / f as a comparison of the two
// interpretation-plane normals (CylinderBoundaryLineCost) implies -- for a
// short segment (tens of pixels) that comparison over-weights the
// direction by (f / L)^2 and, through the convergence of the two lines,
// the axis' tilt in depth. With weight = 1 / (sqrt(2) sigma_pos) the
// segment's middle has standard deviation sigma_pos (pixels).
//
// The points are given in normalised camera coordinates (undistorted);
// the distance of (x, y, 1) to the plane n is n.(x, y, 1) / |(n_x, n_y)|,
// in normalised units, times `focal_px` for pixels.
struct CylinderBoundarySegmentCost {
  CylinderBoundarySegmentCost(const Eigen::Vector2d& start_normalized,
                              const Eigen::Vector2d& end_normalized,
                              const Eigen::Vector3d& observed_plane_normal,
                              const Eigen::Vector3d& origin0,
                              const Eigen::Vector3d& e1,
                              const Eigen::Vector3d& e2, double focal_px,
                              double weight)
      : observed_(observed_plane_normal.normalized()),
        origin0_(origin0),
        e1_(e1),
        e2_(e2),
        scale_(focal_px * weight) {
    const Eigen::Vector2d m = 0.5 * (start_normalized + end_normalized);
    const Eigen::Vector2d h =
        (end_normalized - start_normalized) / (2.0 * std::sqrt(3.0));
    q_[0] = Eigen::Vector3d(m.x() + h.x(), m.y() + h.y(), 1.0);
    q_[1] = Eigen::Vector3d(m.x() - h.x(), m.y() - h.y(), 1.0);
  }

  template <typename T>
  bool operator()(const T* axis, const T* offset, const T* radius,
                  T* residual) const {
    T o[3];
    CylinderOriginFromOffset(origin0_, e1_, e2_, offset, o);
    const T norm =
        ceres::sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
    const T a[3] = {axis[0] / norm, axis[1] / norm, axis[2] / norm};
    T n[3];
    if (!NearerCylinderBoundary(a, o, radius[0], observed_, n)) return false;
    const T s = ceres::sqrt(n[0] * n[0] + n[1] * n[1]);
    for (int k = 0; k < 2; ++k) {
      const T d = n[0] * T(q_[k].x()) + n[1] * T(q_[k].y()) + n[2];
      residual[k] = T(scale_) * d / s;
    }
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector2d& start_normalized,
                                     const Eigen::Vector2d& end_normalized,
                                     const Eigen::Vector3d& observed,
                                     const Eigen::Vector3d& origin0,
                                     const Eigen::Vector3d& e1,
                                     const Eigen::Vector3d& e2,
                                     double focal_px, double weight) {
    return new ceres::AutoDiffCostFunction<CylinderBoundarySegmentCost, 2, 3,
                                           2, 1>(
        new CylinderBoundarySegmentCost(start_normalized, end_normalized,
                                        observed, origin0, e1, e2, focal_px,
                                        weight));
  }

 private:
  Eigen::Vector3d observed_, origin0_, e1_, e2_;
  Eigen::Vector3d q_[2];
  double scale_;
};

}  // namespace treemorph
