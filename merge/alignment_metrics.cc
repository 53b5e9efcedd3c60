#include "merge/alignment_metrics.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace treemorph {

Eigen::Vector3d TrunkPointAtHeight(const Cylinder& c, const Plane* ground,
                                   double height_m) {
  if (!ground) return c.point;
  Eigen::Vector3d axis = c.axis.normalized();
  const double denom = ground->normal.dot(axis);
  if (std::abs(denom) < 1e-6) return c.point;
  if (denom < 0) axis = -axis;
  const double s =
      ground->normal.dot(ground->point - c.point) / ground->normal.dot(axis);
  return c.point + (s + height_m) * axis;
}

double DistanceToAxis(const Cylinder& c, const Eigen::Vector3d& x) {
  const Eigen::Vector3d a = c.axis.normalized();
  const Eigen::Vector3d d = x - c.point;
  return (d - d.dot(a) * a).norm();
}

TrunkAlignment ComputeTrunkAlignment(const std::string& tree_id,
                                     const Cylinder& front_trunk,
                                     const Plane* front_ground,
                                     const Cylinder& back_trunk,
                                     const Plane* back_ground,
                                     double height_m) {
  TrunkAlignment a;
  a.tree_id = tree_id;
  a.measurement_height_m = height_m;
  const Plane* gf = front_ground ? front_ground : back_ground;
  const Plane* gb = back_ground ? back_ground : front_ground;
  const Eigen::Vector3d mf = TrunkPointAtHeight(front_trunk, gf, height_m);
  const Eigen::Vector3d mb = TrunkPointAtHeight(back_trunk, gb, height_m);
  a.front_to_back_m = DistanceToAxis(back_trunk, mf);
  a.back_to_front_m = DistanceToAxis(front_trunk, mb);
  a.distance_m = 0.5 * (a.front_to_back_m + a.back_to_front_m);
  const Eigen::Vector3d af = front_trunk.axis.normalized();
  const Eigen::Vector3d ab = back_trunk.axis.normalized();
  a.axis_angle_deg =
      std::atan2(af.cross(ab).norm(), std::abs(af.dot(ab))) * 180.0 / M_PI;
  if (front_ground && back_ground) {
    a.ground_offset_m = std::abs(
        front_ground->normal.dot(back_ground->point - front_ground->point));
  }
  return a;
}

std::vector<TrunkAlignment> ComputeRowAlignment(const SideSemantics& front,
                                                const SideSemantics& back,
                                                double default_height_m) {
  std::vector<TrunkAlignment> out;
  for (const auto& tf : front.trunks) {
    if (tf.status != "ok") continue;
    const TrunkObject* tb = back.FindTrunk(tf.tree_id);
    if (!tb || tb->status != "ok") continue;
    const GroundObject* gf = front.FindGround(tf.tree_id);
    const GroundObject* gb = back.FindGround(tf.tree_id);
    const Plane* pf = gf && gf->status == "ok" ? &gf->plane : nullptr;
    const Plane* pb = gb && gb->status == "ok" ? &gb->plane : nullptr;
    const double h = tf.measurement_height_m
                         ? *tf.measurement_height_m
                         : (tb->measurement_height_m ? *tb->measurement_height_m
                                                     : default_height_m);
    out.push_back(ComputeTrunkAlignment(tf.tree_id, tf.cylinder, pf,
                                        tb->cylinder, pb, h));
  }
  return out;
}

AlignmentSummary Summarize(const std::vector<TrunkAlignment>& a) {
  AlignmentSummary s;
  s.num_trees = a.size();
  if (a.empty()) return s;
  double sum = 0, sq = 0;
  for (const auto& t : a) {
    sum += t.distance_m;
    sq += t.distance_m * t.distance_m;
    s.max_m = std::max(s.max_m, t.distance_m);
  }
  s.mean_m = sum / a.size();
  s.rms_m = std::sqrt(sq / a.size());
  return s;
}

TrajectoryError ComputeTrajectoryError(
    const std::vector<Eigen::Vector3d>& est,
    const std::vector<Eigen::Vector3d>& truth) {
  if (est.size() != truth.size() || est.size() < 3) {
    throw std::invalid_argument(
        "ComputeTrajectoryError needs two lists of the same size (>= 3)");
  }
  const double n = static_cast<double>(est.size());
  Eigen::Vector3d me = Eigen::Vector3d::Zero(), mt = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < est.size(); ++i) {
    me += est[i] / n;
    mt += truth[i] / n;
  }
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < est.size(); ++i) {
    h += (est[i] - me) * (truth[i] - mt).transpose();
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(
      h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) =
      (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1 : 1;
  const Eigen::Matrix3d r = svd.matrixV() * d * svd.matrixU().transpose();
  TrajectoryError e;
  e.truth_from_estimated = Rigid3d(r, Eigen::Vector3d(mt - r * me));
  double sq = 0;
  for (size_t i = 0; i < est.size(); ++i) {
    const double err = (e.truth_from_estimated * est[i] - truth[i]).norm();
    sq += err * err;
    e.max_m = std::max(e.max_m, err);
  }
  e.rms_m = std::sqrt(sq / n);
  return e;
}

}  // namespace treemorph
