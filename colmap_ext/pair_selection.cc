#include "colmap_ext/pair_selection.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <stdexcept>
#include <tuple>

#include "colmap_ext/row_dataset.h"

namespace treemorph {

CoarseDepth CoarseDepth::FromDepth(const cv::Mat& depth_m, int stride,
                                   double min_depth_m, double max_depth_m) {
  CoarseDepth c;
  c.stride = std::max(1, stride);
  if (depth_m.empty()) return c;
  const int w = (depth_m.cols + c.stride - 1) / c.stride;
  const int h = (depth_m.rows + c.stride - 1) / c.stride;
  c.depth = cv::Mat(h, w, CV_32F, cv::Scalar(0));
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const float z = depth_m.at<float>(v * c.stride, u * c.stride);
      if (z >= min_depth_m && z <= max_depth_m) c.depth.at<float>(v, u) = z;
    }
  }
  return c;
}

void PairSelectionOptions::Check() const {
  for (const int d : sequential_offsets) {
    if (d < 1) {
      throw std::invalid_argument(
          "PairSelectionOptions.sequential_offsets must be >= 1");
    }
  }
  if (num_loop_pairs < 0 || num_far_pairs < 0 || loop_spacing < 1 ||
      far_min_offset < 1) {
    throw std::invalid_argument(
        "PairSelectionOptions: num_loop_pairs, num_far_pairs >= 0, "
        "loop_spacing, far_min_offset >= 1");
  }
  if (!(far_min_overlap > 0 && far_min_overlap <= 1)) {
    throw std::invalid_argument(
        "PairSelectionOptions.far_min_overlap must be in (0, 1]");
  }
  if (!(min_overlap > 0 && min_overlap <= 1)) {
    throw std::invalid_argument(
        "PairSelectionOptions.min_overlap must be in (0, 1]");
  }
  if (!(max_relative_depth_error > 0)) {
    throw std::invalid_argument(
        "PairSelectionOptions.max_relative_depth_error must be > 0");
  }
  if (!(max_centre_distance_m > 0)) {
    throw std::invalid_argument(
        "PairSelectionOptions.max_centre_distance_m must be > 0");
  }
  if (sample_step < 1) {
    throw std::invalid_argument("PairSelectionOptions.sample_step must be >= 1");
  }
}

double DirectedOverlap(const CoarseDepth& a, const Rigid3d& world_from_a,
                       const CoarseDepth& b, const Rigid3d& world_from_b,
                       const CameraIntrinsics& camera,
                       const PairSelectionOptions& options) {
  if (a.depth.empty() || b.depth.empty()) return 0;
  const Rigid3d b_from_a = world_from_b.Inverse() * world_from_a;
  int total = 0, seen = 0;
  for (int v = 0; v < a.depth.rows; v += options.sample_step) {
    for (int u = 0; u < a.depth.cols; u += options.sample_step) {
      const float z = a.depth.at<float>(v, u);
      if (!(z > 0)) continue;
      ++total;
      const Eigen::Vector3d x =
          b_from_a * BackProjectDepthPixel(
                         camera, Eigen::Vector2d(u * a.stride, v * a.stride), z);
      Eigen::Vector2d uv;
      if (!camera.ImageFromCamera(x, &uv)) continue;
      const int ub = static_cast<int>(std::lround(uv.x() / b.stride));
      const int vb = static_cast<int>(std::lround(uv.y() / b.stride));
      if (uv.x() < 0 || uv.y() < 0 || uv.x() > camera.width - 1 ||
          uv.y() > camera.height - 1 || ub >= b.depth.cols ||
          vb >= b.depth.rows) {
        continue;
      }
      const float zb = b.depth.at<float>(vb, ub);
      if (zb > 0 &&
          std::abs(zb - x.z()) <= options.max_relative_depth_error * x.z()) {
        ++seen;
      }
    }
  }
  return total > 0 ? static_cast<double>(seen) / total : 0;
}

std::vector<SelectedPair> SelectPairs(
    const std::vector<std::optional<Rigid3d>>& world_from_cam,
    const std::vector<CoarseDepth>& depth, const CameraIntrinsics& camera,
    const PairSelectionOptions& options) {
  options.Check();
  if (world_from_cam.size() != depth.size()) {
    throw std::invalid_argument("SelectPairs: poses and depth maps differ in number");
  }
  const int n = static_cast<int>(world_from_cam.size());
  auto overlap = [&](int i, int j, bool far = false) {
    const double a = DirectedOverlap(depth[i], *world_from_cam[i], depth[j],
                                     *world_from_cam[j], camera, options);
    if (a < (far ? options.far_min_overlap : options.min_overlap)) return a;
    return std::min(a, DirectedOverlap(depth[j], *world_from_cam[j], depth[i],
                                       *world_from_cam[i], camera, options));
  };
  std::vector<SelectedPair> pairs;
  int max_offset = 0;
  for (const int d : options.sequential_offsets) max_offset = std::max(max_offset, d);
  std::vector<int> offsets = options.sequential_offsets;
  std::sort(offsets.begin(), offsets.end());
  offsets.erase(std::unique(offsets.begin(), offsets.end()), offsets.end());
  for (int i = 0; i < n; ++i) {
    if (!world_from_cam[i]) continue;
    for (const int d : offsets) {
      const int j = i + d;
      if (j >= n || !world_from_cam[j]) continue;
      const double ov = overlap(i, j);
      if (ov >= options.min_overlap) pairs.push_back({i, j, ov, true});
    }
  }
  if (options.num_loop_pairs == 0 && options.num_far_pairs == 0) return pairs;

  // Hash grid of the camera centres.
  const double cell = options.max_centre_distance_m;
  std::map<std::tuple<long, long, long>, std::vector<int>> grid;
  auto key = [&](const Eigen::Vector3d& c) {
    return std::make_tuple(static_cast<long>(std::floor(c.x() / cell)),
                           static_cast<long>(std::floor(c.y() / cell)),
                           static_cast<long>(std::floor(c.z() / cell)));
  };
  for (int i = 0; i < n; ++i) {
    if (world_from_cam[i]) grid[key(world_from_cam[i]->translation)].push_back(i);
  }
  // Non-sequential partners are chosen per frame among the frames on either
  // side of it in time, so that a frame of the second pass gets its own
  // partners too (not only those that frames of the first pass chose). Two
  // classes, each with its own quota: frames near in time (beyond the
  // sequential offsets, within far_min_offset) and frames far in time (the
  // other pass, a return along the row), which see the same surface from
  // another height and so share less of it (far_min_overlap).
  std::set<std::pair<int, int>> have;
  for (const SelectedPair& p : pairs) have.insert({p.i, p.j});
  const int far_offset = std::max(options.far_min_offset, max_offset + 1);
  for (int i = 0; i < n; ++i) {
    if (!world_from_cam[i]) continue;
    const Eigen::Vector3d c = world_from_cam[i]->translation;
    const auto [kx, ky, kz] = key(c);
    std::vector<std::pair<double, int>> near_time, far_time;
    for (long dx = -1; dx <= 1; ++dx) {
      for (long dy = -1; dy <= 1; ++dy) {
        for (long dz = -1; dz <= 1; ++dz) {
          const auto it = grid.find(std::make_tuple(kx + dx, ky + dy, kz + dz));
          if (it == grid.end()) continue;
          for (const int j : it->second) {
            const int dt = std::abs(j - i);
            if (dt <= max_offset) continue;
            if ((world_from_cam[j]->translation - c).norm() >
                options.max_centre_distance_m) {
              continue;
            }
            const bool far = dt >= far_offset;
            if (far ? options.num_far_pairs == 0 : options.num_loop_pairs == 0) {
              continue;
            }
            const double ov = overlap(std::min(i, j), std::max(i, j), far);
            if (ov >= (far ? options.far_min_overlap : options.min_overlap)) {
              (far ? far_time : near_time).emplace_back(ov, j);
            }
          }
        }
      }
    }
    auto choose = [&](std::vector<std::pair<double, int>>& candidates, int quota) {
      std::sort(candidates.begin(), candidates.end(),
                [](const auto& a, const auto& b) {
                  return a.first != b.first ? a.first > b.first
                                            : a.second < b.second;
                });
      std::vector<int> chosen;
      for (const auto& [ov, j] : candidates) {
        if (static_cast<int>(chosen.size()) >= quota) break;
        bool near = false;
        for (const int k : chosen) near |= std::abs(k - j) < options.loop_spacing;
        if (near) continue;
        chosen.push_back(j);
        const std::pair<int, int> key_ij(std::min(i, j), std::max(i, j));
        if (have.insert(key_ij).second) {
          pairs.push_back({key_ij.first, key_ij.second, ov, false});
        }
      }
    };
    choose(near_time, options.num_loop_pairs);
    choose(far_time, options.num_far_pairs);
  }
  return pairs;
}

}  // namespace treemorph
