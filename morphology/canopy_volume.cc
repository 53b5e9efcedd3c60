#include "morphology/canopy_volume.h"

#include "colmap_ext/statistics.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>

#include "colmap_ext/error.h"

namespace treemorph {
namespace {

double Extent(std::vector<double> values, double lower_percentile) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  return InterpolatedQuantile(values, 1.0 - lower_percentile / 100.0) -
         InterpolatedQuantile(values, lower_percentile / 100.0);
}

// Unit horizontal direction across the row: up x along, normalised.
Eigen::Vector3d Across(const Eigen::Vector3d& up,
                       const Eigen::Vector3d& along) {
  return up.normalized().cross(along).normalized();
}

}  // namespace

void AlphaCurveOptions::Check() const {
  RequireOption(min_radius_m > 0, "AlphaCurveOptions", "min_radius_m",
                "must be > 0");
  RequireOption(max_radius_m > min_radius_m, "AlphaCurveOptions",
                "max_radius_m", "must be > min_radius_m");
  RequireOption(num_steps >= 2, "AlphaCurveOptions", "num_steps",
                "must be >= 2");
}

std::vector<double> AlphaCurveOptions::Radii() const {
  std::vector<double> radii(num_steps);
  for (int i = 0; i < num_steps; ++i) {
    const double f = static_cast<double>(i) / (num_steps - 1);
    radii[i] = log_spacing
                   ? min_radius_m * std::pow(max_radius_m / min_radius_m, f)
                   : min_radius_m + f * (max_radius_m - min_radius_m);
  }
  return radii;
}

std::vector<AlphaCurvePoint> VolumeCurve(const AlphaShape& shape,
                                         const AlphaCurveOptions& options) {
  options.Check();
  std::vector<AlphaCurvePoint> curve;
  for (double r : options.Radii()) {
    const AlphaShapeTopology t = shape.Topology(r);
    curve.push_back(
        {r, t.volume_m3, t.num_components, t.num_voids, t.void_volume_m3});
  }
  return curve;
}

void AlphaSelectionOptions::Check() const {
  RequireOption(fixed_radius_m >= 0, "AlphaSelectionOptions", "fixed_radius_m",
                "must be >= 0 (0 = automatic)");
  curve.Check();
  RequireOption(
      min_main_component_fraction > 0 && min_main_component_fraction <= 1,
      "AlphaSelectionOptions", "min_main_component_fraction",
      "must be in (0, 1]");
  RequireOption(max_void_fraction >= 0 && max_void_fraction < 1,
                "AlphaSelectionOptions", "max_void_fraction",
                "must be in [0, 1)");
  RequireOption(min_point_coverage >= 0 && min_point_coverage <= 1,
                "AlphaSelectionOptions", "min_point_coverage",
                "must be in [0, 1]");
  RequireOption(refine_iterations >= 0 && refine_iterations <= 60,
                "AlphaSelectionOptions", "refine_iterations",
                "must be in [0, 60]");
}

bool IsHoleFreeSolid(const AlphaShapeTopology& t,
                     const AlphaSelectionOptions& options) {
  if (t.volume_m3 <= 0) return false;
  if (t.largest_component_volume_m3 <
      options.min_main_component_fraction * t.volume_m3) {
    return false;
  }
  if (t.void_volume_m3 >
      options.max_void_fraction * (t.volume_m3 + t.void_volume_m3)) {
    return false;
  }
  return t.point_coverage >= options.min_point_coverage;
}

AlphaSelection SelectAlphaRadius(const AlphaShape& shape,
                                 const AlphaSelectionOptions& options) {
  options.Check();
  AlphaSelection selection;
  if (options.fixed_radius_m > 0) {
    selection.radius_m = options.fixed_radius_m;
    selection.status = "fixed";
    selection.topology = shape.Topology(options.fixed_radius_m);
    return selection;
  }
  const std::vector<double> radii = options.curve.Radii();
  double previous = 0.0;
  for (double r : radii) {
    AlphaShapeTopology t = shape.Topology(r);
    if (!IsHoleFreeSolid(t, options)) {
      previous = r;
      selection.topology = t;
      continue;
    }
    double lo = previous, hi = r;
    for (int i = 0; i < options.refine_iterations && lo > 0; ++i) {
      const double mid = 0.5 * (lo + hi);
      AlphaShapeTopology tm = shape.Topology(mid);
      if (IsHoleFreeSolid(tm, options)) {
        hi = mid;
        t = tm;
      } else {
        lo = mid;
      }
    }
    selection.radius_m = hi;
    selection.topology = t;
    selection.status = "ok";
    return selection;
  }
  selection.status = "no_hole_free_radius";
  return selection;
}

void CanopyWidthOptions::Check() const {
  RequireOption(lower_percentile >= 0 && lower_percentile < 50,
                "CanopyWidthOptions", "lower_percentile", "must be in [0, 50)");
}

CanopyWidth MeasureCanopyWidth(const std::vector<Eigen::Vector3d>& canopy,
                               const Eigen::Vector3d& up,
                               const Eigen::Vector3d& along_in,
                               const CanopyWidthOptions& options) {
  options.Check();
  const Eigen::Vector3d u = up.normalized();
  const Eigen::Vector3d along = (along_in - along_in.dot(u) * u).normalized();
  const Eigen::Vector3d across = Across(u, along);
  std::vector<double> a, c;
  a.reserve(canopy.size());
  c.reserve(canopy.size());
  for (const Eigen::Vector3d& p : canopy) {
    a.push_back(p.dot(along));
    c.push_back(p.dot(across));
  }
  CanopyWidth w;
  w.along_m = Extent(a, options.lower_percentile);
  w.across_m = Extent(c, options.lower_percentile);
  return w;
}

CylinderModel MeasureCylinderModel(const std::vector<Eigen::Vector3d>& canopy,
                                   const Eigen::Vector3d& up,
                                   const Eigen::Vector3d& along,
                                   const CanopyWidthOptions& options) {
  const CanopyWidth w = MeasureCanopyWidth(canopy, up, along, options);
  std::vector<double> h;
  h.reserve(canopy.size());
  const Eigen::Vector3d u = up.normalized();
  for (const Eigen::Vector3d& p : canopy) h.push_back(p.dot(u));
  CylinderModel m;
  m.diameter_m = 0.5 * (w.along_m + w.across_m);
  m.height_m = Extent(h, options.lower_percentile);
  m.volume_m3 = M_PI / 4.0 * m.diameter_m * m.diameter_m * m.height_m;
  return m;
}

void CanopyBaseOptions::Check() const {
  RequireOption(min_radius_m > 0, "CanopyBaseOptions", "min_radius_m",
                "must be > 0");
  RequireOption(bin_m > 0, "CanopyBaseOptions", "bin_m", "must be > 0");
  RequireOption(max_gap_m >= bin_m, "CanopyBaseOptions", "max_gap_m",
                "must be >= bin_m");
  RequireOption(foliage_min_excess_green > -1 && foliage_min_excess_green < 2,
                "CanopyBaseOptions", "foliage_min_excess_green",
                "must be in (-1, 2)");
  RequireOption(foliage_min_share >= 0 && foliage_min_share <= 1,
                "CanopyBaseOptions", "foliage_min_share", "must be in [0, 1]");
  RequireOption(foliage_min_tree_share >= 0 && foliage_min_tree_share <= 1,
                "CanopyBaseOptions", "foliage_min_tree_share",
                "must be in [0, 1]");
  RequireOption(min_run_share >= 0 && min_run_share <= 1, "CanopyBaseOptions",
                "min_run_share", "must be in [0, 1]");
}

double ExcessGreen(const std::array<uint8_t, 3>& rgb) {
  const double sum = double(rgb[0]) + rgb[1] + rgb[2];
  if (sum <= 0) return 0;
  return (2.0 * rgb[1] - rgb[0] - rgb[2]) / sum;
}

std::optional<double> DetectCanopyBase(
    const std::vector<Eigen::Vector3d>& points, const Plane& ground,
    const Eigen::Vector3d& trunk_point, const Eigen::Vector3d& trunk_axis,
    const CanopyBaseOptions& options,
    const std::vector<std::array<uint8_t, 3>>* colors) {
  options.Check();
  if (colors && colors->size() != points.size()) {
    throw std::invalid_argument(
        "DetectCanopyBase: colors must have one entry per point");
  }
  const Eigen::Vector3d up = ground.normal.normalized();
  const Eigen::Vector3d axis = trunk_axis.normalized();
  // slice index -> (off-trunk points, foliage-coloured ones)
  std::map<long, std::pair<int, int>> bins;
  size_t off_trunk = 0, foliage = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3d& p = points[i];
    // Horizontal distance from the trunk axis at the point's height.
    const Eigen::Vector3d d = p - trunk_point;
    const double along_axis = d.dot(axis);
    const Eigen::Vector3d axis_point = trunk_point + along_axis * axis;
    Eigen::Vector3d off = p - axis_point;
    off -= off.dot(up) * up;
    if (off.norm() <= options.min_radius_m) continue;
    const double height = ground.SignedDistance(p);
    auto& bin = bins[static_cast<long>(std::floor(height / options.bin_m))];
    ++bin.first;
    ++off_trunk;
    if (colors &&
        ExcessGreen((*colors)[i]) >= options.foliage_min_excess_green) {
      ++bin.second;
      ++foliage;
    }
  }
  const bool by_colour =
      colors && options.use_foliage_colour && off_trunk > 0 &&
      foliage >= options.foliage_min_tree_share * off_trunk;
  if (by_colour) {
    for (auto it = bins.begin(); it != bins.end();) {
      if (it->second.second < options.foliage_min_share * it->second.first) {
        it = bins.erase(it);
      } else {
        ++it;
      }
    }
  }
  if (bins.empty()) return std::nullopt;
  const long max_gap_bins =
      static_cast<long>(std::ceil(options.max_gap_m / options.bin_m - 1e-9));
  // Runs of slices separated by gaps of at least max_gap_bins, top down.
  struct Run {
    long bottom;
    int count;
  };
  std::vector<Run> runs;
  int total = 0;
  for (auto it = bins.rbegin(); it != bins.rend(); ++it) {
    const int n = by_colour ? it->second.second : it->second.first;
    total += n;
    if (runs.empty() || runs.back().bottom - it->first - 1 >= max_gap_bins) {
      runs.push_back({it->first, n});
    } else {
      runs.back().bottom = it->first;
      runs.back().count += n;
    }
  }
  // The walk down starts at the highest run that holds min_run_share of
  // the points: a few stray points above a gap (a wire, a neighbour's leaf,
  // a pole's top) do not stop it there.
  for (const Run& r : runs) {
    if (r.count >= options.min_run_share * total) return r.bottom * options.bin_m;
  }
  return runs.back().bottom * options.bin_m;
}

}  // namespace treemorph
