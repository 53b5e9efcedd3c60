#include "semantic/cylinder.h"

#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>

namespace treemorph {

std::optional<Cylinder> CylinderFromNinePoints(
    const std::vector<Eigen::Vector3d>& points, double max_eigen_ratio,
    double max_null_ratio) {
  if (points.size() < 9) return std::nullopt;
  // Condition the system: centre and scale the points.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  double scale = 0.0;
  for (const auto& p : points) scale += (p - mean).norm();
  scale /= static_cast<double>(points.size());
  if (!(scale > 0.0)) return std::nullopt;

  Eigen::MatrixXd m(points.size(), 10);
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3d q = (points[i] - mean) / scale;
    m.row(i) << q.x() * q.x(), q.y() * q.y(), q.z() * q.z(), 2 * q.x() * q.y(),
        2 * q.x() * q.z(), 2 * q.y() * q.z(), 2 * q.x(), 2 * q.y(), 2 * q.z(),
        1.0;
  }
  Eigen::VectorXd c;
  if (points.size() == 9) {
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(m, Eigen::ComputeFullV);
    c = svd.matrixV().col(9);
  } else {
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(m, Eigen::ComputeThinV);
    c = svd.matrixV().col(9);
  }
  Eigen::Matrix3d a;
  a << c(0), c(3), c(4), c(3), c(1), c(5), c(4), c(5), c(2);
  const Eigen::Vector3d b(c(6), c(7), c(8));
  const double d = c(9);

  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(a);
  if (eig.info() != Eigen::Success) return std::nullopt;
  // Order by |eigenvalue|: the smallest belongs to the axis.
  int idx[3] = {0, 1, 2};
  const Eigen::Vector3d ev = eig.eigenvalues();
  std::sort(idx, idx + 3,
            [&](int i, int j) { return std::abs(ev(i)) < std::abs(ev(j)); });
  const double l0 = ev(idx[0]), l1 = ev(idx[1]), l2 = ev(idx[2]);
  if (l1 * l2 <= 0.0) return std::nullopt;  // not an elliptic cylinder
  if (std::abs(l2) > max_eigen_ratio * std::abs(l1)) return std::nullopt;
  if (std::abs(l0) > max_null_ratio * std::abs(l2)) return std::nullopt;
  const double s = 0.5 * (l1 + l2);
  const Eigen::Vector3d axis = eig.eigenvectors().col(idx[0]).normalized();
  // Project to the nearest cylinder quadric: A = s (I - a a^T).
  const Eigen::Matrix3d p =
      Eigen::Matrix3d::Identity() - axis * axis.transpose();
  // b = -s P x0 for an axis point x0 (taken perpendicular to the axis).
  const Eigen::Vector3d x0 = -(p * b) / s;
  // d = s (x0^T P x0 - r^2).
  const double r2 = x0.dot(p * x0) - d / s;
  if (!(r2 > 0.0)) return std::nullopt;
  Cylinder cyl;
  cyl.axis = axis;
  cyl.point = mean + scale * x0;
  cyl.radius = scale * std::sqrt(r2);
  return cyl;
}

std::optional<Cylinder> CylinderFromTwoOrientedPoints(
    const Eigen::Vector3d& p1, const Eigen::Vector3d& n1,
    const Eigen::Vector3d& p2, const Eigen::Vector3d& n2,
    double min_normal_angle_rad) {
  const Eigen::Vector3d u1 = n1.normalized(), u2 = n2.normalized();
  Eigen::Vector3d axis = u1.cross(u2);
  const double s = axis.norm();
  if (!(s > std::sin(min_normal_angle_rad))) return std::nullopt;
  axis /= s;
  // Work in the plane perpendicular to the axis: normals projected there.
  const Eigen::Matrix3d p =
      Eigen::Matrix3d::Identity() - axis * axis.transpose();
  const Eigen::Vector3d m1 = (p * u1).normalized(), m2 = (p * u2).normalized();
  const Eigen::Vector3d q1 = p * p1, q2 = p * p2;
  // q1 - t1 m1 = q2 - t2 m2 (least squares in the plane).
  Eigen::Matrix<double, 3, 2> a;
  a.col(0) = -m1;
  a.col(1) = m2;
  const Eigen::Vector2d t =
      a.colPivHouseholderQr().solve(Eigen::Vector3d(q2 - q1));
  // Both points must see the centre on the same side of their normals.
  if (t(0) * t(1) <= 0.0) return std::nullopt;
  const Eigen::Vector3d centre = 0.5 * ((q1 - t(0) * m1) + (q2 - t(1) * m2));
  const double r = 0.5 * ((q1 - centre).norm() + (q2 - centre).norm());
  if (!(r > 0.0) || !std::isfinite(r)) return std::nullopt;
  Cylinder cyl;
  cyl.axis = axis;
  // The plane-projected centre plus the axial component of the points.
  cyl.point = centre + axis * axis.dot(0.5 * (p1 + p2));
  cyl.radius = r;
  return cyl;
}

Cylinder CanonicalCylinder(const Cylinder& cylinder,
                           const Eigen::Vector3d& reference) {
  Cylinder c = cylinder;
  c.axis.normalize();
  c.point = c.point + c.axis * c.axis.dot(reference - c.point);
  return c;
}

void OrthonormalBasis(const Eigen::Vector3d& axis, Eigen::Vector3d* e1,
                      Eigen::Vector3d* e2) {
  const Eigen::Vector3d a = axis.normalized();
  const Eigen::Vector3d t = std::abs(a.x()) < 0.9 ? Eigen::Vector3d::UnitX()
                                                  : Eigen::Vector3d::UnitY();
  *e1 = (t - a.dot(t) * a).normalized();
  *e2 = a.cross(*e1);
}

void AxialExtent(const Cylinder& cylinder,
                 const std::vector<Eigen::Vector3d>& points, double* min_s,
                 double* max_s) {
  double lo = std::numeric_limits<double>::infinity();
  double hi = -lo;
  for (const auto& x : points) {
    const double s = cylinder.axis.dot(x - cylinder.point);
    lo = std::min(lo, s);
    hi = std::max(hi, s);
  }
  if (points.empty()) lo = hi = 0.0;
  *min_s = lo;
  *max_s = hi;
}

bool FitCircleAlgebraic(const std::vector<Eigen::Vector2d>& points,
                        Eigen::Vector2d* centre, double* radius) {
  if (points.size() < 3) return false;
  Eigen::Vector2d m = Eigen::Vector2d::Zero();
  for (const auto& q : points) m += q;
  m /= static_cast<double>(points.size());
  Eigen::MatrixXd a(points.size(), 3);
  Eigen::VectorXd b(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector2d x = points[i] - m;
    a.row(i) << x.x(), x.y(), 1.0;
    b(i) = -x.squaredNorm();
  }
  const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(a);
  if (qr.rank() < 3) return false;  // collinear (or repeated) points
  const Eigen::Vector3d sol = qr.solve(b);
  if (!sol.allFinite()) return false;
  const Eigen::Vector2d c(-sol(0) / 2, -sol(1) / 2);
  const double r2 = c.squaredNorm() - sol(2);
  if (!(r2 > 0) || !std::isfinite(r2)) return false;
  *centre = m + c;
  *radius = std::sqrt(r2);
  return true;
}

}  // namespace treemorph
