#include "semantic/trellis_plane.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <unordered_map>

#include "colmap_ext/error.h"
#include "colmap_ext/statistics.h"

namespace treemorph {
namespace {

struct CellKey {
  int x, y, z;
  bool operator==(const CellKey& o) const {
    return x == o.x && y == o.y && z == o.z;
  }
};
struct CellHash {
  size_t operator()(const CellKey& k) const {
    return (static_cast<size_t>(k.x) * 73856093u) ^
           (static_cast<size_t>(k.y) * 19349663u) ^
           (static_cast<size_t>(k.z) * 83492791u);
  }
};

CellKey KeyOf(const Eigen::Vector3d& p, double cell) {
  return {static_cast<int>(std::floor(p.x() / cell)),
          static_cast<int>(std::floor(p.y() / cell)),
          static_cast<int>(std::floor(p.z() / cell))};
}

}  // namespace

void TrellisPlaneOptions::Check() const {
  RequireOption(corridor_half_width_m > 0, "TrellisPlaneOptions",
                "corridor_half_width_m", "must be > 0");
  RequireOption(max_height_m > min_height_m, "TrellisPlaneOptions",
                "max_height_m", "must exceed min_height_m");
  RequireOption(beyond_ends_m >= 0, "TrellisPlaneOptions", "beyond_ends_m",
                "must be >= 0");
  RequireOption(neighbor_radius_m > 0, "TrellisPlaneOptions",
                "neighbor_radius_m", "must be > 0");
  RequireOption(min_neighbors >= 2, "TrellisPlaneOptions", "min_neighbors",
                "must be >= 2");
  RequireOption(min_linearity > 0.5 && min_linearity <= 1,
                "TrellisPlaneOptions", "min_linearity", "must be in (0.5, 1]");
  RequireOption(max_angle_deg > 0 && max_angle_deg < 90, "TrellisPlaneOptions",
                "max_angle_deg", "must be in (0, 90)");
  RequireOption(min_along_coverage >= 0 && min_along_coverage <= 1,
                "TrellisPlaneOptions", "min_along_coverage",
                "must be in [0, 1]");
  RequireOption(min_height_span_m >= 0, "TrellisPlaneOptions",
                "min_height_span_m", "must be >= 0");
  RequireOption(min_wire_points >= 10, "TrellisPlaneOptions", "min_wire_points",
                "must be >= 10");
  RequireOption(huber_sigmas > 0, "TrellisPlaneOptions", "huber_sigmas",
                "must be > 0");
}

TrellisPlane DetectTrellisPlane(
    const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& up,
    const std::vector<Eigen::Vector3d>& trunk_points,
    const TrellisPlaneOptions& o) {
  o.Check();
  TrellisPlane out;
  if (trunk_points.size() < 2 || !(up.norm() > 0)) {
    out.message = "fewer than 2 trunks";
    return out;
  }
  // 1. Row frame.
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : trunk_points) c += p;
  c /= static_cast<double>(trunk_points.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : trunk_points) cov += (p - c) * (p - c).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Eigen::Vector3d x = eig.eigenvectors().col(2);
  Eigen::Vector3d z = up.normalized();
  z = (z - z.dot(x) * x).normalized();
  const Eigen::Vector3d y = z.cross(x);
  double along_min = 1e300, along_max = -1e300;
  for (const auto& p : trunk_points) {
    along_min = std::min(along_min, (p - c).dot(x));
    along_max = std::max(along_max, (p - c).dot(x));
  }
  const double span = along_max - along_min;
  if (!(span > 0.5)) {
    out.message = "trunks span less than 0.5 m along the row";
    return out;
  }
  out.row_direction = x;
  // 2. Corridor, in row coordinates (along, across, height), averaged on a
  // voxel grid of a quarter of the neighbourhood radius (the raw depth
  // samples repeat each wire point in every frame that sees it).
  const double voxel = 0.25 * o.neighbor_radius_m;
  std::unordered_map<CellKey, std::pair<Eigen::Vector3d, int>, CellHash> vox;
  for (const auto& p : points) {
    const Eigen::Vector3d d = p - c;
    const Eigen::Vector3d q(d.dot(x), d.dot(y), d.dot(z));
    if (std::abs(q.y()) > o.corridor_half_width_m) continue;
    if (q.z() < o.min_height_m || q.z() > o.max_height_m) continue;
    if (q.x() < along_min - o.beyond_ends_m ||
        q.x() > along_max + o.beyond_ends_m) {
      continue;
    }
    ++out.num_corridor_points;
    const auto it =
        vox.try_emplace(KeyOf(q, voxel), Eigen::Vector3d::Zero(), 0).first;
    it->second.first += q;
    ++it->second.second;
  }
  std::vector<Eigen::Vector3d> cloud;
  cloud.reserve(vox.size());
  for (const auto& kv : vox) {
    cloud.push_back(kv.second.first / static_cast<double>(kv.second.second));
  }
  // 3. Wire points: a linear neighbourhood along the row.
  const double r = o.neighbor_radius_m;
  std::unordered_map<CellKey, std::vector<int>, CellHash> grid;
  for (int i = 0; i < static_cast<int>(cloud.size()); ++i) {
    grid[KeyOf(cloud[i], r)].push_back(i);
  }
  // A wire's neighbourhood holds a tube of voxels through the sphere: 2 r /
  // voxel = 8 along it, a few across where the depth spreads its points
  // (up to about 2 cm: 8 per slice); a clump of leaves fills the sphere
  // (about 270 voxels).
  const int max_neighbors = static_cast<int>(std::ceil(8.0 * 2.0 * r / voxel));
  const double cos_max = std::cos(o.max_angle_deg * M_PI / 180.0);
  std::vector<Eigen::Vector3d> wires;
  for (const Eigen::Vector3d& p : cloud) {
    const CellKey k = KeyOf(p, r);
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Matrix3d second = Eigen::Matrix3d::Zero();
    int n = 0;
    for (int dx = -1; dx <= 1 && n <= max_neighbors; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = grid.find({k.x + dx, k.y + dy, k.z + dz});
          if (it == grid.end()) continue;
          for (const int j : it->second) {
            const Eigen::Vector3d d = cloud[j] - p;
            if (d.squaredNorm() > r * r) continue;
            sum += cloud[j];
            second += cloud[j] * cloud[j].transpose();
            ++n;
          }
        }
      }
    }
    if (n < o.min_neighbors || n > max_neighbors) continue;
    const Eigen::Vector3d mean = sum / n;
    const Eigen::Matrix3d cv = second / n - mean * mean.transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> e(cv);
    const double l1 = e.eigenvalues()(2), l2 = e.eigenvalues()(1);
    if (!(l1 > 0) || l1 / (l1 + l2) < o.min_linearity) continue;
    // Row coordinates: the row direction is (1, 0, 0).
    if (std::abs(e.eigenvectors().col(2).x()) < cos_max) continue;
    wires.push_back(p);
  }
  out.num_wire_points = static_cast<int>(wires.size());
  if (out.num_wire_points < o.min_wire_points) {
    out.message = "too few wire points (" + std::to_string(wires.size()) + ")";
    return out;
  }
  std::vector<double> alongs, heights;
  for (const auto& w : wires) {
    alongs.push_back(w.x());
    heights.push_back(w.z());
  }
  out.along_span_m = Quantile(alongs, 0.95) - Quantile(alongs, 0.05);
  out.height_span_m = Quantile(heights, 0.95) - Quantile(heights, 0.05);
  if (out.along_span_m < o.min_along_coverage * span) {
    out.message = "wire points cover too little of the row";
    return out;
  }
  if (out.height_span_m < o.min_height_span_m) {
    out.message = "wire points span too little height (one wire)";
    return out;
  }
  // 4. across = a + b along + c height, IRLS with Huber weights.
  const double xm = UpperMedian(alongs), zm = UpperMedian(heights);
  Eigen::Vector3d beta = Eigen::Vector3d::Zero();
  double scale = 0;
  std::vector<double> w(wires.size(), 1.0);
  for (int it = 0; it < 10; ++it) {
    Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
    Eigen::Vector3d atb = Eigen::Vector3d::Zero();
    for (size_t i = 0; i < wires.size(); ++i) {
      const Eigen::Vector3d a(1.0, wires[i].x() - xm, wires[i].z() - zm);
      ata += w[i] * a * a.transpose();
      atb += w[i] * a * wires[i].y();
    }
    beta = ata.ldlt().solve(atb);
    std::vector<double> res(wires.size());
    for (size_t i = 0; i < wires.size(); ++i) {
      res[i] = wires[i].y() - beta.dot(Eigen::Vector3d(1.0, wires[i].x() - xm,
                                                       wires[i].z() - zm));
    }
    std::vector<double> abs_res(res.size());
    for (size_t i = 0; i < res.size(); ++i) abs_res[i] = std::abs(res[i]);
    scale = std::max(1e-4, 1.4826 * UpperMedian(abs_res));
    const double k = o.huber_sigmas * scale;
    for (size_t i = 0; i < res.size(); ++i) {
      w[i] = std::abs(res[i]) <= k ? 1.0 : k / std::abs(res[i]);
    }
  }
  double sxx = 0, szz = 0;
  for (size_t i = 0; i < wires.size(); ++i) {
    sxx += w[i] * (wires[i].x() - xm) * (wires[i].x() - xm);
    szz += w[i] * (wires[i].z() - zm) * (wires[i].z() - zm);
  }
  out.rms_m = scale;
  // Neighbouring voxels of one wire are not independent (the depth error
  // of a wire is shared along it over the stereo window): the standard
  // deviations use the number of voxels per neighbourhood radius as one
  // measurement.
  const double dependence = std::max(1.0, r / voxel);
  out.tilt_sigma_rad = scale * std::sqrt(dependence / std::max(szz, 1e-12));
  out.yaw_sigma_rad = scale * std::sqrt(dependence / std::max(sxx, 1e-12));
  // Plane: y - b x - c z = a (row coordinates, about (xm, 0, zm)).
  Eigen::Vector3d n_row(-beta(1), 1.0, -beta(2));
  n_row.normalize();
  const Eigen::Vector3d p_row(xm, beta(0), zm);
  out.plane.normal =
      (n_row.x() * x + n_row.y() * y + n_row.z() * z).normalized();
  out.plane.point = c + p_row.x() * x + p_row.y() * y + p_row.z() * z;
  out.found = true;
  return out;
}

}  // namespace treemorph
