#include "morphology/tree_height.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "colmap_ext/error.h"

namespace treemorph {

void TreeHeightOptions::Check() const {
  if (!(top_percentile > 0 && top_percentile <= 100)) {
    throw std::invalid_argument(
        "TreeHeightOptions.top_percentile must be in (0, 100]");
  }
}

void VisibilityOptions::Check() const {
  RequireOption(border_px >= 0, "VisibilityOptions", "border_px",
                "must be >= 0");
  RequireOption(min_depth_m >= 0, "VisibilityOptions", "min_depth_m",
                "must be >= 0");
  RequireOption(max_depth_m > min_depth_m, "VisibilityOptions", "max_depth_m",
                "must be > min_depth_m");
  RequireOption(top_clearance_m >= 0, "VisibilityOptions", "top_clearance_m",
                "must be >= 0");
  RequireOption(sample_spacing_m > 0, "VisibilityOptions", "sample_spacing_m",
                "must be > 0");
}

std::optional<TreeHeight> MeasureTreeHeight(
    const std::vector<Eigen::Vector3d>& shape_points, const Plane& ground,
    const TreeHeightOptions& options) {
  options.Check();
  if (shape_points.empty()) return std::nullopt;
  Plane g = ground;
  g.normal.normalize();
  std::vector<std::pair<double, size_t>> h(shape_points.size());
  for (size_t i = 0; i < shape_points.size(); ++i) {
    h[i] = {g.SignedDistance(shape_points[i]), i};
  }
  std::sort(h.begin(), h.end());
  // Nearest-rank percentile: the point at rank ceil(q/100 * n).
  const size_t n = h.size();
  size_t rank =
      static_cast<size_t>(std::ceil(options.top_percentile / 100.0 * n));
  rank = std::clamp<size_t>(rank, 1, n);
  TreeHeight out;
  out.height_m = h[rank - 1].first;
  out.top_point = shape_points[h[rank - 1].second];
  out.num_points = n;
  return out;
}

VisibilityPredicate FrustumVisibility(std::vector<ViewCamera> cameras,
                                      const VisibilityOptions& options) {
  options.Check();
  std::vector<Eigen::Vector3d> centers;
  for (const ViewCamera& c : cameras) {
    centers.push_back(c.cam_from_world.Inverse().translation);
  }
  return [cameras = std::move(cameras), centers = std::move(centers), options](
             const Eigen::Vector3d& x, const Eigen::Vector3d& n) {
    for (size_t i = 0; i < cameras.size(); ++i) {
      const ViewCamera& c = cameras[i];
      if (n.squaredNorm() > 0 && n.dot(centers[i] - x) <= 0) continue;
      const Eigen::Vector3d xc = c.cam_from_world * x;
      if (xc.z() < options.min_depth_m || xc.z() > options.max_depth_m)
        continue;
      const double u = c.fx * xc.x() / xc.z() + c.cx;
      const double v = c.fy * xc.y() / xc.z() + c.cy;
      if (u >= options.border_px && u <= c.width - 1 - options.border_px &&
          v >= options.border_px && v <= c.height - 1 - options.border_px) {
        return true;
      }
    }
    return false;
  };
}

bool TopObserved(const Eigen::Vector3d& top_point, const Eigen::Vector3d& up,
                 const VisibilityPredicate& visible,
                 const VisibilityOptions& options) {
  options.Check();
  return visible(top_point + options.top_clearance_m * up.normalized(),
                 Eigen::Vector3d::Zero());
}

bool TopObservedFromBorderFlags(const std::vector<double>& heights,
                                const std::vector<bool>& near_top_border,
                                double band_m) {
  if (heights.empty() || heights.size() != near_top_border.size()) return false;
  const double top = *std::max_element(heights.begin(), heights.end());
  size_t in_band = 0, flagged = 0;
  for (size_t i = 0; i < heights.size(); ++i) {
    if (heights[i] < top - band_m) continue;
    ++in_band;
    flagged += near_top_border[i];
  }
  return 2 * flagged < in_band;
}

double ObservedSurfaceShare(const TriangleMesh& hull,
                            const VisibilityPredicate& visible,
                            const VisibilityOptions& options) {
  options.Check();
  double total = 0, seen = 0;
  for (const Eigen::Vector3i& t : hull.triangles) {
    const Eigen::Vector3d& a = hull.vertices[t[0]];
    const Eigen::Vector3d& b = hull.vertices[t[1]];
    const Eigen::Vector3d& c = hull.vertices[t[2]];
    const Eigen::Vector3d cross = (b - a).cross(c - a);
    const double area = 0.5 * cross.norm();
    if (area <= 0) continue;
    const Eigen::Vector3d normal = cross.normalized();
    const double edge =
        std::max({(b - a).norm(), (c - b).norm(), (a - c).norm()});
    const int k = std::max(
        1, static_cast<int>(std::ceil(edge / options.sample_spacing_m)));
    // k^2 congruent sub-triangles (k(k+1)/2 upright, k(k-1)/2 inverted);
    // their centroids in barycentric coordinates.
    int num = 0, num_seen = 0;
    for (int i = 0; i < k; ++i) {
      for (int j = 0; j < k - i; ++j) {
        const double s = (i + 1.0 / 3.0) / k, r = (j + 1.0 / 3.0) / k;
        ++num;
        num_seen += visible(a + s * (b - a) + r * (c - a), normal);
        if (j < k - i - 1) {
          const double s2 = (i + 2.0 / 3.0) / k, r2 = (j + 2.0 / 3.0) / k;
          ++num;
          num_seen += visible(a + s2 * (b - a) + r2 * (c - a), normal);
        }
      }
    }
    total += area;
    seen += area * num_seen / num;
  }
  return total > 0 ? seen / total : 0.0;
}

}  // namespace treemorph
