#include "merge/drift.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>
#include <stdexcept>
#include <unordered_map>

#include "merge/semantic_transform.h"

namespace treemorph {

void DriftOptions::Check() const {
  if (!std::isfinite(yaw_deg_per_10m)) {
    throw std::invalid_argument("DriftOptions.yaw_deg_per_10m must be finite");
  }
  if (!(walk_sigma_m_per_sqrt_m >= 0) ||
      !std::isfinite(walk_sigma_m_per_sqrt_m)) {
    throw std::invalid_argument(
        "DriftOptions.walk_sigma_m_per_sqrt_m must be non-negative");
  }
  if (up && !(up->norm() > 0)) {
    throw std::invalid_argument("DriftOptions.up must be a non-zero vector");
  }
}

DriftReport InjectDrift(const DriftOptions& options, Reconstruction* rec,
                        SideSemantics* semantics) {
  options.Check();
  DriftReport report;
  report.num_images = rec->images.size();
  report.num_points = rec->points3D.size();
  if (rec->images.empty()) return report;
  const Reconstruction old_rec = *rec;

  std::vector<size_t> order(rec->images.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return rec->images[a].name < rec->images[b].name;
  });

  Eigen::Vector3d up = Eigen::Vector3d::Zero();
  if (options.up) {
    up = options.up->normalized();
  } else {
    for (const auto& im : rec->images) {
      up += im.cam_from_world.RotationMatrix().transpose() *
            Eigen::Vector3d(0, -1, 0);
    }
    up = up.norm() > 0 ? up.normalized() : Eigen::Vector3d::UnitZ();
  }

  std::mt19937_64 rng(options.seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::unordered_map<image_t, Rigid3d> correction;
  std::unordered_map<image_t, size_t> rank;  // time order
  Eigen::Vector3d prev_c = Eigen::Vector3d::Zero(), prev_new = prev_c;
  double s = 0;
  for (size_t k = 0; k < order.size(); ++k) {
    const ModelImage& im = rec->images[order[k]];
    const Eigen::Vector3d c = old_rec.ProjectionCenter(im.image_id);
    Eigen::Vector3d c_new = c;
    double theta_deg = 0;
    if (k > 0) {
      const double ds = (c - prev_c).norm();
      s += ds;
      theta_deg = options.yaw_deg_per_10m * s / 10.0;
      const Eigen::Matrix3d r =
          Eigen::AngleAxisd(theta_deg * M_PI / 180.0, up).toRotationMatrix();
      const double sigma = options.walk_sigma_m_per_sqrt_m * std::sqrt(ds);
      const Eigen::Vector3d w(normal(rng) * sigma, normal(rng) * sigma,
                              normal(rng) * sigma);
      c_new = prev_new + r * (c - prev_c) + w;
    }
    const Eigen::Matrix3d r =
        Eigen::AngleAxisd(theta_deg * M_PI / 180.0, up).toRotationMatrix();
    const Rigid3d d(r, Eigen::Vector3d(c_new - r * c));
    correction[im.image_id] = d;
    rank[im.image_id] = k;
    report.corrections.emplace_back(im.image_id, d);
    report.max_camera_displacement_m =
        std::max(report.max_camera_displacement_m, (c_new - c).norm());
    report.final_yaw_deg = theta_deg;
    prev_c = c;
    prev_new = c_new;
  }
  report.path_length_m = s;

  for (auto& im : rec->images) {
    // cam_from_new = cam_from_old * old_from_new.
    im.cam_from_world = im.cam_from_world * correction[im.image_id].Inverse();
  }
  for (auto& p : rec->points3D) {
    image_t first = 0;
    size_t best = std::numeric_limits<size_t>::max();
    for (const auto& el : p.track) {
      auto it = rank.find(el.image_id);
      if (it != rank.end() && it->second < best) {
        best = it->second;
        first = el.image_id;
      }
    }
    if (best == std::numeric_limits<size_t>::max()) {
      double best_d = std::numeric_limits<double>::infinity();
      for (const auto& im : old_rec.images) {
        const double dd =
            (old_rec.ProjectionCenter(im.image_id) - p.xyz).norm();
        if (dd < best_d) {
          best_d = dd;
          first = im.image_id;
        }
      }
    }
    p.xyz = correction[first] * p.xyz;
  }
  rec->Reindex();
  if (semantics) MoveSemanticsWithCameras(old_rec, *rec, semantics);
  return report;
}

}  // namespace treemorph
