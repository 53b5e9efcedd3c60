#include "morphology/surface_smoothing.h"

#include <cmath>
#include <unordered_map>

namespace treemorph {
namespace {

struct CellHash {
  size_t operator()(const Eigen::Vector3i& k) const {
    return static_cast<size_t>(k.x() * 73856093LL ^ k.y() * 19349663LL ^
                               k.z() * 83492791LL);
  }
};

}  // namespace

std::vector<Eigen::Vector3d> SmoothSurfaceNoise(
    const std::vector<Eigen::Vector3d>& points, double radius_m) {
  if (!(radius_m > 0) || points.empty()) return points;
  const double r2 = radius_m * radius_m;
  const auto cell_of = [radius_m](const Eigen::Vector3d& x) {
    return Eigen::Vector3i(static_cast<int>(std::floor(x.x() / radius_m)),
                           static_cast<int>(std::floor(x.y() / radius_m)),
                           static_cast<int>(std::floor(x.z() / radius_m)));
  };
  std::unordered_map<Eigen::Vector3i, std::vector<size_t>, CellHash> grid;
  grid.reserve(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    if (points[i].allFinite()) grid[cell_of(points[i])].push_back(i);
  }
  std::vector<Eigen::Vector3d> out(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3d& x = points[i];
    if (!x.allFinite()) {
      out[i] = x;
      continue;
    }
    const Eigen::Vector3i c = cell_of(x);
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    size_t n = 0;
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = grid.find(c + Eigen::Vector3i(dx, dy, dz));
          if (it == grid.end()) continue;
          for (size_t j : it->second) {
            if ((points[j] - x).squaredNorm() <= r2) {
              sum += points[j];
              ++n;
            }
          }
        }
      }
    }
    out[i] = sum / static_cast<double>(n);  // n >= 1: the point itself
  }
  return out;
}

}  // namespace treemorph
