#include "merge/semantic_transform.h"

namespace treemorph {

Cylinder TransformCylinder(const Rigid3d& t, const Cylinder& c) {
  Cylinder out = c;
  out.point = t * c.point;
  out.axis = (t.RotationMatrix() * c.axis).normalized();
  return out;
}

Plane TransformPlane(const Rigid3d& t, const Plane& p) {
  Plane out = p;
  out.point = t * p.point;
  out.normal = (t.RotationMatrix() * p.normal).normalized();
  return out;
}

void TransformReconstruction(const Rigid3d& new_from_old, Reconstruction* rec) {
  const Rigid3d old_from_new = new_from_old.Inverse();
  for (auto& image : rec->images) {
    image.cam_from_world = image.cam_from_world * old_from_new;
  }
  for (auto& p : rec->points3D) p.xyz = new_from_old * p.xyz;
}

void TransformSideSemantics(const Rigid3d& t, SideSemantics* s) {
  for (auto& trunk : s->trunks) {
    trunk.cylinder = TransformCylinder(t, trunk.cylinder);
    for (auto& f : trunk.frame_fits)
      f.cylinder = TransformCylinder(t, f.cylinder);
  }
  for (auto& g : s->grounds) g.plane = TransformPlane(t, g.plane);
}

Rigid3d AverageRigid(const std::vector<Rigid3d>& transforms) {
  if (transforms.empty()) return Rigid3d();
  const Eigen::Quaterniond q0 = transforms[0].rotation.normalized();
  Eigen::Vector4d q_sum = Eigen::Vector4d::Zero();
  Eigen::Vector3d t_sum = Eigen::Vector3d::Zero();
  for (const auto& t : transforms) {
    Eigen::Quaterniond q = t.rotation.normalized();
    if (q.dot(q0) < 0) q.coeffs() = -q.coeffs();
    q_sum += q.coeffs();
    t_sum += t.translation;
  }
  Eigen::Quaterniond q;
  q.coeffs() = q_sum.normalized();
  return Rigid3d(
      q, Eigen::Vector3d(t_sum / static_cast<double>(transforms.size())));
}

void MoveSemanticsWithCameras(const Reconstruction& old_rec,
                              const Reconstruction& new_rec, SideSemantics* s) {
  auto correction = [&](const std::string& name, Rigid3d* d) {
    const ModelImage* o = old_rec.FindImageByName(name);
    const ModelImage* n = new_rec.FindImageByName(name);
    if (!o || !n) return false;
    *d = n->cam_from_world.Inverse() * o->cam_from_world;
    return true;
  };
  auto mean_correction = [&](const std::vector<ObjectObservation>& obs,
                             Rigid3d* d) {
    std::vector<Rigid3d> ds;
    for (const auto& ob : obs) {
      Rigid3d c;
      if (correction(ob.image_name, &c)) ds.push_back(c);
    }
    if (ds.empty()) return false;
    *d = AverageRigid(ds);
    return true;
  };
  for (auto& trunk : s->trunks) {
    Rigid3d d;
    if (mean_correction(trunk.observations, &d)) {
      trunk.cylinder = TransformCylinder(d, trunk.cylinder);
    }
    for (auto& f : trunk.frame_fits) {
      Rigid3d df;
      if (correction(f.image_name, &df))
        f.cylinder = TransformCylinder(df, f.cylinder);
    }
  }
  for (auto& g : s->grounds) {
    Rigid3d d;
    if (mean_correction(g.observations, &d))
      g.plane = TransformPlane(d, g.plane);
  }
}

}  // namespace treemorph
