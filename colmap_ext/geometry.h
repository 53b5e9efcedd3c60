#pragma once

// Typed geometry shared by every library of the toolkit.
//
// Conventions (written once, here):
//  * `a_from_b` maps a point in frame b into frame a: x_a = R * x_b + t.
//  * Cameras: x right, y down, z forward (OpenCV / COLMAP).
//  * COLMAP stores poses as cam_from_world with a Hamilton quaternion in the
//    order w, x, y, z. The only conversion between that array and
//    Eigen::Quaterniond is QuaternionFromColmap / QuaternionToColmap below.

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace treemorph {

// Eigen::Quaterniond from COLMAP's w-first array. Not normalised: values are
// kept bit-exact so that a model round-trips byte-identically.
inline Eigen::Quaterniond QuaternionFromColmap(const double qvec_wxyz[4]) {
  return Eigen::Quaterniond(qvec_wxyz[0], qvec_wxyz[1], qvec_wxyz[2],
                            qvec_wxyz[3]);
}

// COLMAP's w-first array from an Eigen::Quaterniond (no normalisation).
inline void QuaternionToColmap(const Eigen::Quaterniond& q,
                               double qvec_wxyz[4]) {
  qvec_wxyz[0] = q.w();
  qvec_wxyz[1] = q.x();
  qvec_wxyz[2] = q.y();
  qvec_wxyz[3] = q.z();
}

// A rigid transform b -> a (named a_from_b by its users).
// [v]x: SkewSymmetric(v) * w == v.cross(w).
inline Eigen::Matrix3d SkewSymmetric(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

struct Rigid3d {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Rigid3d() = default;
  Rigid3d(const Eigen::Quaterniond& r, const Eigen::Vector3d& t)
      : rotation(r), translation(t) {}
  Rigid3d(const Eigen::Matrix3d& r, const Eigen::Vector3d& t)
      : rotation(Eigen::Quaterniond(r)), translation(t) {}

  Eigen::Matrix3d RotationMatrix() const {
    return rotation.normalized().toRotationMatrix();
  }
  Eigen::Matrix<double, 3, 4> ToMatrix3x4() const {
    Eigen::Matrix<double, 3, 4> m;
    m.leftCols<3>() = RotationMatrix();
    m.col(3) = translation;
    return m;
  }
  Eigen::Matrix4d ToMatrix4() const {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.topLeftCorner<3, 3>() = RotationMatrix();
    m.topRightCorner<3, 1>() = translation;
    return m;
  }
  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const {
    return rotation.normalized() * x + translation;
  }
  // (a_from_b * b_from_c) = a_from_c.
  Rigid3d operator*(const Rigid3d& other) const {
    const Eigen::Quaterniond r = rotation.normalized();
    return Rigid3d(Eigen::Quaterniond(r * other.rotation.normalized()),
                   Eigen::Vector3d(r * other.translation + translation));
  }
  Rigid3d Inverse() const {
    const Eigen::Quaterniond r_inv = rotation.normalized().conjugate();
    return Rigid3d(r_inv, Eigen::Vector3d(-(r_inv * translation)));
  }
};

// A similarity transform: x_a = scale * R * x_b + t.
struct Sim3d {
  double scale = 1.0;
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const {
    return scale * (rotation.normalized() * x) + translation;
  }
  Sim3d Inverse() const {
    Sim3d inv;
    inv.scale = 1.0 / scale;
    inv.rotation = rotation.normalized().conjugate();
    inv.translation = -(inv.scale * (inv.rotation * translation));
    return inv;
  }
};

// A cylinder: points at distance `radius` from the line point + s * axis.
// `axis` is unit length. Trunks (Sec. "Trunk Cylinder").
struct Cylinder {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  double radius = 0.0;

  // Signed distance of x from the cylinder surface (positive outside).
  double SignedDistance(const Eigen::Vector3d& x) const {
    const Eigen::Vector3d d = x - point;
    return (d - d.dot(axis) * axis).norm() - radius;
  }
};

// A plane through `point` with unit `normal`. Local grounds (Sec. "Local
// Ground Plane"); the normal points up, away from the soil.
struct Plane {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();

  double SignedDistance(const Eigen::Vector3d& x) const {
    return normal.dot(x - point);
  }
};

}  // namespace treemorph
