#include "morphology/measure_trees.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <unordered_map>
#include <unordered_set>

#include "morphology/surface_smoothing.h"

namespace treemorph {

void MeasureOptions::Check() const {
  segmentation.Check();
  canopy_base.Check();
  alpha.Check();
  height.Check();
  width.Check();
  visibility.Check();
  if (!(surface_smoothing_radius_m >= 0)) {
    throw std::invalid_argument(
        "MeasureOptions.surface_smoothing_radius_m must be >= 0");
  }
  if (voxel_subsample_m < 0) {
    throw std::invalid_argument(
        "MeasureOptions.voxel_subsample_m must be >= 0");
  }
  if (min_canopy_points < 4) {
    throw std::invalid_argument(
        "MeasureOptions.min_canopy_points must be >= 4");
  }
  if (min_foliage_component_points < 0) {
    throw std::invalid_argument(
        "MeasureOptions.min_foliage_component_points must be >= 0");
  }
  if (!(crown_cell_m > 0)) {
    throw std::invalid_argument("MeasureOptions.crown_cell_m must be > 0");
  }
  if (!(max_side_offset_m >= 0)) {
    throw std::invalid_argument(
        "MeasureOptions.max_side_offset_m must be >= 0");
  }
}

std::vector<Eigen::Vector3d> VoxelSubsample(
    const std::vector<Eigen::Vector3d>& points, double voxel_m) {
  if (voxel_m <= 0) return points;
  struct Hash {
    size_t operator()(const Eigen::Vector3i& k) const {
      return static_cast<size_t>(k.x() * 73856093LL ^ k.y() * 19349663LL ^
                                 k.z() * 83492791LL);
    }
  };
  std::unordered_set<Eigen::Vector3i, Hash> seen;
  std::vector<Eigen::Vector3d> out;
  for (const Eigen::Vector3d& p : points) {
    const Eigen::Vector3i k = (p / voxel_m).array().floor().cast<int>();
    if (seen.insert(k).second) out.push_back(p);
  }
  return out;
}

SideRegistration SideRegistrationFromName(const std::string& name) {
  if (name == "none") return SideRegistration::kNone;
  if (name == "ground") return SideRegistration::kGround;
  if (name == "crown") return SideRegistration::kCrown;
  throw std::invalid_argument("--side_registration '" + name +
                              "': must be none, ground or crown");
}

std::optional<double> CrownSideOffset(
    const std::vector<Eigen::Vector3d>& canopy,
    const std::vector<int8_t>& sides, const Eigen::Vector3d& up_in,
    double cell_m, int min_cells) {
  if (sides.size() != canopy.size()) {
    throw std::invalid_argument("CrownSideOffset: sides and points differ");
  }
  if (!(cell_m > 0) || canopy.empty()) return std::nullopt;
  const Eigen::Vector3d up = up_in.normalized();
  Eigen::Vector3d e1 = up.cross(Eigen::Vector3d::UnitX());
  if (e1.norm() < 0.1) e1 = up.cross(Eigen::Vector3d::UnitY());
  e1.normalize();
  const Eigen::Vector3d e2 = up.cross(e1);
  struct Hash {
    size_t operator()(const std::pair<int, int>& k) const {
      return static_cast<size_t>(k.first * 73856093LL ^ k.second * 19349663LL);
    }
  };
  std::unordered_map<std::pair<int, int>, std::array<double, 2>, Hash> top;
  double h_min = std::numeric_limits<double>::infinity();
  const double none = -std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < canopy.size(); ++i) {
    const int s = sides[i];
    const double h = up.dot(canopy[i]);
    h_min = std::min(h_min, h);
    if (s != 0 && s != 1) continue;
    const std::pair<int, int> k(
        static_cast<int>(std::floor(e1.dot(canopy[i]) / cell_m)),
        static_cast<int>(std::floor(e2.dot(canopy[i]) / cell_m)));
    auto it = top.try_emplace(k, std::array<double, 2>{none, none}).first;
    it->second[s] = std::max(it->second[s], h);
  }
  double h_max = none;
  for (const auto& [k, t] : top) {
    if (t[0] > none && t[1] > none) h_max = std::max(h_max, std::max(t[0], t[1]));
  }
  std::vector<double> diffs;
  for (const auto& [k, t] : top) {
    if (t[0] > none && t[1] > none &&
        std::max(t[0], t[1]) > 0.5 * (h_min + h_max)) {
      diffs.push_back(t[1] - t[0]);
    }
  }
  if (static_cast<int>(diffs.size()) < std::max(1, min_cells)) {
    return std::nullopt;
  }
  std::nth_element(diffs.begin(), diffs.begin() + diffs.size() / 2,
                   diffs.end());
  return diffs[diffs.size() / 2];
}

namespace {

// Moves each point of side s (0 front, 1 back) by shift[s] along `up`;
// points of no side stay.
void MoveSides(const std::vector<int8_t>& sides, const double shift[2],
               const Eigen::Vector3d& up, std::vector<Eigen::Vector3d>* points) {
  for (size_t i = 0; i < points->size(); ++i) {
    const int s = sides[i];
    if (s == 0 || s == 1) (*points)[i] += shift[s] * up;
  }
}

}  // namespace

TreeMeasurement MeasureTree(
    const std::vector<Eigen::Vector3d>& tree_points, const TreeInput& tree,
    const Plane& ground_in, const Eigen::Vector3d& along,
    const MeasureOptions& options, const VisibilityPredicate* visible,
    const std::vector<std::array<uint8_t, 3>>* colors,
    const std::vector<int8_t>* sides) {
  options.Check();
  if (sides && sides->size() != tree_points.size()) {
    throw std::invalid_argument("MeasureTree: " +
                                std::to_string(sides->size()) +
                                " sides for " +
                                std::to_string(tree_points.size()) + " points");
  }
  const auto start = std::chrono::steady_clock::now();
  TreeMeasurement m;
  m.tree_id = tree.seed.id;
  m.seed = tree.seed;
  m.along = along;
  m.trunk_diameter_m = tree.trunk_diameter_m;
  m.trunk_diameter_front_m = tree.trunk_diameter_front_m;
  m.trunk_diameter_back_m = tree.trunk_diameter_back_m;
  m.num_points = tree_points.size();
  Plane ground = ground_in;
  ground.normal.normalize();
  const Eigen::Vector3d up = ground.normal;
  m.base = TrunkBase(tree.seed, ground);
  // The sides registered at the ground: each side's points moved along the
  // ground normal by the offset between where the trunk axis meets that
  // side's ground and where it meets the mean ground.
  std::vector<Eigen::Vector3d> registered;
  if (sides && tree.ground_front && tree.ground_back &&
      options.side_registration == SideRegistration::kGround) {
    const double offset[2] = {
        up.dot(m.base - TrunkBase(tree.seed, *tree.ground_front)),
        up.dot(m.base - TrunkBase(tree.seed, *tree.ground_back))};
    m.side_offset_m = offset[0] - offset[1];  // back above front
    if (std::abs(*m.side_offset_m) <= options.max_side_offset_m) {
      registered = tree_points;
      MoveSides(*sides, offset, up, &registered);
      m.sides_registered = true;
    }
  }
  const std::vector<Eigen::Vector3d>& points =
      m.sides_registered ? registered : tree_points;
  auto finish = [&](const std::string& status) {
    if (m.status == "ok") m.status = status;
    m.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
    return m;
  };
  if (tree_points.size() < options.min_canopy_points) {
    return finish("too_few_points");
  }

  // Canopy: the points above the canopy base.
  std::optional<double> base_height = tree.canopy_base_height_m;
  if (!base_height) {
    base_height = DetectCanopyBase(points, ground, tree.seed.trunk_point,
                                   tree.seed.trunk_axis, options.canopy_base,
                                   colors);
  }
  if (!base_height) return finish("no_canopy");
  m.canopy_base_height_m = *base_height;
  const bool at_crown =
      sides && options.side_registration == SideRegistration::kCrown;
  std::vector<size_t> canopy_indices;
  for (size_t i = 0; i < points.size(); ++i) {
    if (ground.SignedDistance(points[i]) >= *base_height) {
      canopy_indices.push_back(i);
    }
  }
  if (colors && options.canopy_foliage_only &&
      options.canopy_base.use_foliage_colour) {
    std::vector<size_t> foliage;
    for (size_t i : canopy_indices) {
      if (ExcessGreen((*colors)[i]) >=
          options.canopy_base.foliage_min_excess_green) {
        foliage.push_back(i);
      }
    }
    if (!foliage.empty() &&
        foliage.size() >=
            options.canopy_base.foliage_min_tree_share * canopy_indices.size()) {
      m.num_wood_points = canopy_indices.size() - foliage.size();
      canopy_indices = std::move(foliage);
      // A foliage-coloured pixel among bare wood (a leaf's mixed pixel on a
      // branch) is a foliage speck of its own (voxel components at the
      // segmentation's component_voxel_m): one such point 22 cm below a
      // crown made its hull +8 % (default row, seed 2). A crown's lobe is
      // hundreds of points and stays.
      if (options.min_foliage_component_points > 1) {
        std::vector<Eigen::Vector3d> leaf_points;
        for (size_t i : canopy_indices) leaf_points.push_back(points[i]);
        std::vector<size_t> sizes;
        const std::vector<int> comp = VoxelComponents(
            leaf_points, options.segmentation.component_voxel_m, &sizes);
        std::vector<size_t> kept;
        for (size_t k = 0; k < canopy_indices.size(); ++k) {
          if (sizes[comp[k]] >=
              static_cast<size_t>(options.min_foliage_component_points)) {
            kept.push_back(canopy_indices[k]);
          }
        }
        m.num_isolated_foliage_points = canopy_indices.size() - kept.size();
        canopy_indices = std::move(kept);
      }
    }
  }
  std::vector<Eigen::Vector3d> canopy;
  std::vector<int8_t> canopy_sides;
  for (size_t i : canopy_indices) {
    canopy.push_back(points[i]);
    if (at_crown) canopy_sides.push_back((*sides)[i]);
  }
  if (at_crown) {
    m.side_offset_m =
        CrownSideOffset(canopy, canopy_sides, up, options.crown_cell_m,
                        options.crown_min_cells);
    if (m.side_offset_m &&
        std::abs(*m.side_offset_m) <= options.max_side_offset_m) {
      const double half[2] = {0.5 * *m.side_offset_m,
                              -0.5 * *m.side_offset_m};
      MoveSides(canopy_sides, half, up, &canopy);
      m.sides_registered = true;
    }
  }
  m.num_canopy_points = canopy.size();
  if (canopy.size() < options.min_canopy_points) {
    return finish("too_few_canopy_points");
  }
  canopy = SmoothSurfaceNoise(canopy, options.surface_smoothing_radius_m);

  const CanopyWidth width =
      MeasureCanopyWidth(canopy, up, along, options.width);
  m.canopy_width_along_m = width.along_m;
  m.canopy_width_across_m = width.across_m;
  m.cylinder = MeasureCylinderModel(canopy, up, along, options.width);
  m.canopy_volume_cylinder_m3 = m.cylinder->volume_m3;

  const std::vector<Eigen::Vector3d> alpha_input =
      VoxelSubsample(canopy, options.voxel_subsample_m);
  m.num_alpha_input_points = alpha_input.size();
  const AlphaShape shape(alpha_input);
  if (!shape.is_solid()) return finish("flat_canopy");
  m.canopy_volume_convex_hull_m3 = shape.ConvexHullVolume();
  if (options.keep_meshes) m.hull_mesh = shape.ConvexHullMesh();
  if (options.compute_curve) m.curve = VolumeCurve(shape, options.alpha.curve);

  const AlphaSelection selection = SelectAlphaRadius(shape, options.alpha);
  m.alpha_selection = selection.status == "ok" ? "automatic" : selection.status;
  m.topology = selection.topology;
  if (!selection.radius_m) return finish("no_hole_free_alpha");
  const double radius = *selection.radius_m;
  m.alpha_m = radius;
  m.canopy_volume_alpha_m3 = selection.topology.volume_m3;
  if (options.keep_meshes) m.alpha_mesh = shape.BoundaryMesh(radius);

  // Height: the alpha shape's points over the local ground.
  std::vector<Eigen::Vector3d> shape_points;
  for (size_t i : shape.ShapePointIndices(radius)) {
    shape_points.push_back(alpha_input[i]);
  }
  const std::optional<TreeHeight> height =
      MeasureTreeHeight(shape_points, ground, options.height);
  if (visible) {
    m.observed_canopy_share = ObservedSurfaceShare(
        shape.ConvexHullMesh(), *visible, options.visibility);
  }
  if (!height) return finish("no_alpha_shape");
  if (visible) {
    m.top_observed =
        TopObserved(height->top_point, up, *visible, options.visibility);
    if (!*m.top_observed) return finish("top_not_observed");
  }
  m.tree_height_m = height->height_m;
  return finish("ok");
}

RowMeasurement MeasureTrees(const PointCloud& cloud,
                            const std::vector<TreeInput>& trees,
                            const MeasureOptions& options,
                            const VisibilityPredicate* visible) {
  options.Check();
  RowMeasurement row;
  std::vector<TreeSeed> seeds;
  for (const TreeInput& t : trees) seeds.push_back(t.seed);
  row.segmentation = SegmentTrees(cloud, seeds, options.segmentation);
  for (size_t i = 0; i < trees.size(); ++i) {
    const TreeSegment& segment = row.segmentation.trees[i];
    TreeMeasurement m;
    if (!trees[i].seed.ground) {
      m.tree_id = trees[i].seed.id;
      m.seed = trees[i].seed;
      m.base = segment.base;
      m.along = segment.along;
      m.trunk_diameter_m = trees[i].trunk_diameter_m;
      m.trunk_diameter_front_m = trees[i].trunk_diameter_front_m;
      m.trunk_diameter_back_m = trees[i].trunk_diameter_back_m;
      m.num_points = segment.point_indices.size();
      m.status = "no_ground";
    } else {
      const bool with_colors = cloud.colors.size() == cloud.size();
      const bool with_sides = cloud.sides.size() == cloud.size();
      std::vector<Eigen::Vector3d> points;
      std::vector<std::array<uint8_t, 3>> colors;
      std::vector<int8_t> sides;
      points.reserve(segment.point_indices.size());
      for (size_t p : segment.point_indices) {
        points.push_back(cloud.positions[p]);
        if (with_colors) colors.push_back(cloud.colors[p]);
        if (with_sides) sides.push_back(cloud.sides[p]);
      }
      m = MeasureTree(points, trees[i], *trees[i].seed.ground, segment.along,
                      options, visible, with_colors ? &colors : nullptr,
                      with_sides ? &sides : nullptr);
    }
    m.pole = segment.pole;
    m.pole_detected = segment.pole_detected;
    m.num_pole_points = segment.num_pole_points;
    m.num_small_component_points = segment.num_small_component_points;
    row.trees.push_back(std::move(m));
  }
  // Along the row: the bases on the row direction, from the first id's end.
  {
    std::vector<size_t> with_base;
    for (size_t i = 0; i < row.trees.size(); ++i) {
      if (row.trees[i].base.allFinite() && row.trees[i].along.norm() > 0.5) {
        with_base.push_back(i);
      }
    }
    if (!with_base.empty()) {
      const Eigen::Vector3d d = row.trees[with_base.front()].along.normalized();
      auto by_id = with_base;
      std::sort(by_id.begin(), by_id.end(), [&](size_t a, size_t b) {
        return row.trees[a].tree_id < row.trees[b].tree_id;
      });
      const double sign =
          d.dot(row.trees[by_id.back()].base - row.trees[by_id.front()].base) <
                  0
              ? -1.0
              : 1.0;
      double lo = std::numeric_limits<double>::infinity();
      for (size_t i : with_base) {
        lo = std::min(lo, sign * d.dot(row.trees[i].base));
      }
      for (size_t i : with_base) {
        row.trees[i].along_row_m = sign * d.dot(row.trees[i].base) - lo;
      }
    }
  }
  return row;
}

}  // namespace treemorph
