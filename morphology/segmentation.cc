#include "morphology/segmentation.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <random>
#include <stdexcept>
#include <unordered_map>

#include "colmap_ext/error.h"
#include "colmap_ext/statistics.h"
#include "semantic/cylinder.h"

namespace treemorph {
namespace {

// Orthonormal horizontal basis (e1, e2) for `up`.
void HorizontalBasis(const Eigen::Vector3d& up, Eigen::Vector3d* e1,
                     Eigen::Vector3d* e2) {
  Eigen::Vector3d a = std::abs(up.x()) < 0.9 ? Eigen::Vector3d::UnitX()
                                             : Eigen::Vector3d::UnitY();
  *e1 = (a - a.dot(up) * up).normalized();
  *e2 = up.cross(*e1);
}

Eigen::Vector3d Horizontal(const Eigen::Vector3d& v,
                           const Eigen::Vector3d& up) {
  return v - v.dot(up) * up;
}

// Horizontal offset of p from the line (point, axis), taken at p's height.
Eigen::Vector3d OffsetFromAxis(const Eigen::Vector3d& p,
                               const Eigen::Vector3d& point,
                               const Eigen::Vector3d& axis,
                               const Eigen::Vector3d& up) {
  const double a_up = axis.dot(up);
  const double t = std::abs(a_up) > 1e-6 ? (p - point).dot(up) / a_up : 0.0;
  return Horizontal(p - (point + t * axis), up);
}

struct Circle2 {
  Eigen::Vector2d center;
  double radius;
};

bool CircleThrough(const Eigen::Vector2d& a, const Eigen::Vector2d& b,
                   const Eigen::Vector2d& c, Circle2* out) {
  const Eigen::Vector2d ab = b - a, ac = c - a;
  const double d = 2.0 * (ab.x() * ac.y() - ab.y() * ac.x());
  if (std::abs(d) < 1e-12) return false;
  const double ab2 = ab.squaredNorm(), ac2 = ac.squaredNorm();
  const Eigen::Vector2d u((ac.y() * ab2 - ab.y() * ac2) / d,
                          (ab.x() * ac2 - ac.x() * ab2) / d);
  out->center = a + u;
  out->radius = u.norm();
  return true;
}

// Algebraic (Kasa) least-squares circle (semantic/cylinder.h).
bool FitCircle(const std::vector<Eigen::Vector2d>& pts, Circle2* out) {
  return FitCircleAlgebraic(pts, &out->center, &out->radius);
}

struct VoxelKey {
  int64_t x, y, z;
  bool operator==(const VoxelKey& o) const {
    return x == o.x && y == o.y && z == o.z;
  }
};
struct VoxelHash {
  size_t operator()(const VoxelKey& k) const {
    return static_cast<size_t>(k.x * 73856093LL ^ k.y * 19349663LL ^
                               k.z * 83492791LL);
  }
};

}  // namespace

void SegmentationOptions::Check() const {
  RequireOption(ground_band_m >= 0, "SegmentationOptions", "ground_band_m",
                "must be >= 0");
  RequireOption(end_half_length_m >= 0, "SegmentationOptions",
                "end_half_length_m", "must be >= 0");
  RequireOption(single_tree_half_length_m > 0, "SegmentationOptions",
                "single_tree_half_length_m", "must be > 0");
  RequireOption(cuboid_half_width_m >= 0, "SegmentationOptions",
                "cuboid_half_width_m",
                "must be >= 0 (0 = the distance to the cutting plane)");
  RequireOption(pole_search_max_height_m > pole_search_min_height_m,
                "SegmentationOptions", "pole_search_max_height_m",
                "must be > pole_search_min_height_m");
  RequireOption(pole_min_distance_m >= 0, "SegmentationOptions",
                "pole_min_distance_m", "must be >= 0");
  RequireOption(pole_max_distance_m > pole_min_distance_m,
                "SegmentationOptions", "pole_max_distance_m",
                "must be > pole_min_distance_m");
  RequireOption(pole_min_radius_m > 0, "SegmentationOptions",
                "pole_min_radius_m", "must be > 0");
  RequireOption(pole_max_radius_m > pole_min_radius_m, "SegmentationOptions",
                "pole_max_radius_m", "must be > pole_min_radius_m");
  RequireOption(pole_inlier_m > 0, "SegmentationOptions", "pole_inlier_m",
                "must be > 0");
  RequireOption(pole_min_inliers >= 3, "SegmentationOptions",
                "pole_min_inliers", "must be >= 3");
  RequireOption(pole_min_height_coverage >= 0 && pole_min_height_coverage <= 1,
                "SegmentationOptions", "pole_min_height_coverage",
                "must be in [0, 1]");
  RequireOption(pole_margin_m >= 0, "SegmentationOptions", "pole_margin_m",
                "must be >= 0");
  RequireOption(pole_max_inside_fraction >= 0, "SegmentationOptions",
                "pole_max_inside_fraction", "must be >= 0");
  RequireOption(pole_track_slice_m > 0, "SegmentationOptions",
                "pole_track_slice_m", "must be > 0");
  RequireOption(pole_detect_slab_m > 0, "SegmentationOptions",
                "pole_detect_slab_m", "must be > 0");
  RequireOption(cut_bin_m > 0, "SegmentationOptions", "cut_bin_m",
                "must be > 0");
  RequireOption(cut_smoothing_m >= 0, "SegmentationOptions", "cut_smoothing_m",
                "must be >= 0");
  RequireOption(cut_search_margin >= 0 && cut_search_margin < 0.5,
                "SegmentationOptions", "cut_search_margin",
                "must be in [0, 0.5)");
  RequireOption(cut_min_points >= 0, "SegmentationOptions", "cut_min_points",
                "must be >= 0");
  RequireOption(cut_band_m >= 0, "SegmentationOptions", "cut_band_m",
                "must be >= 0");
  RequireOption(cut_band_min_points >= 1, "SegmentationOptions",
                "cut_band_min_points", "must be >= 1");
  RequireOption(
      cut_band_max_valley_depth >= 0 && cut_band_max_valley_depth <= 1,
      "SegmentationOptions", "cut_band_max_valley_depth", "must be in [0, 1]");
  RequireOption(pole_ransac_iterations > 0, "SegmentationOptions",
                "pole_ransac_iterations", "must be > 0");
  RequireOption(wire_radius_m > 0, "SegmentationOptions", "wire_radius_m",
                "must be > 0");
  RequireOption(wire_min_neighbors >= 3, "SegmentationOptions",
                "wire_min_neighbors", "must be >= 3");
  RequireOption(wire_max_neighbors > wire_min_neighbors, "SegmentationOptions",
                "wire_max_neighbors", "must be > wire_min_neighbors");
  RequireOption(wire_min_linearity > 0.5 && wire_min_linearity <= 1.0,
                "SegmentationOptions", "wire_min_linearity",
                "must be in (1/2, 1]");
  RequireOption(wire_max_angle_deg >= 0 && wire_max_angle_deg < 90,
                "SegmentationOptions", "wire_max_angle_deg",
                "must be in [0, 90)");
  RequireOption(wire_extend_m >= 0, "SegmentationOptions", "wire_extend_m",
                "must be >= 0");
  RequireOption(wire_extend_tube_m > 0, "SegmentationOptions",
                "wire_extend_tube_m", "must be > 0");
  RequireOption(wire_bridge_max_gap_m >= 0, "SegmentationOptions",
                "wire_bridge_max_gap_m", "must be >= 0");
  RequireOption(wire_min_length_m >= 0, "SegmentationOptions",
                "wire_min_length_m", "must be >= 0");
  RequireOption(wire_track_tolerance_m > 0, "SegmentationOptions",
                "wire_track_tolerance_m", "must be > 0");
  RequireOption(wire_tube_sigmas > 0, "SegmentationOptions", "wire_tube_sigmas",
                "must be > 0");
  RequireOption(wire_tube_min_m > 0, "SegmentationOptions", "wire_tube_min_m",
                "must be > 0");
  RequireOption(wire_tube_max_m >= wire_tube_min_m, "SegmentationOptions",
                "wire_tube_max_m", "must be >= wire_tube_min_m");
  RequireOption(component_voxel_m > 0, "SegmentationOptions",
                "component_voxel_m", "must be > 0");
  RequireOption(min_component_fraction >= 0 && min_component_fraction <= 1,
                "SegmentationOptions", "min_component_fraction",
                "must be in [0, 1]");
}

Eigen::Vector3d TrunkBase(const TreeSeed& tree, const Plane& ground) {
  const Eigen::Vector3d n = ground.normal.normalized();
  const double denom = tree.trunk_axis.dot(n);
  if (std::abs(denom) < 1e-9) return tree.trunk_point;
  const double t = (ground.point - tree.trunk_point).dot(n) / denom;
  return tree.trunk_point + t * tree.trunk_axis;
}

namespace {

// The circle RANSAC of DetectVerticalPole on one height slab; `num_inliers`
// is the refined circle's inlier count.
std::optional<Pole> DetectPoleInSlab(const std::vector<Eigen::Vector3d>& points,
                                     const Eigen::Vector3d& up,
                                     const SegmentationOptions& options,
                                     size_t* num_inliers) {
  if (static_cast<int>(points.size()) < options.pole_min_inliers) {
    return std::nullopt;
  }
  Eigen::Vector3d e1, e2;
  HorizontalBasis(up, &e1, &e2);
  std::vector<Eigen::Vector2d> xy(points.size());
  std::vector<double> h(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    xy[i] = Eigen::Vector2d(points[i].dot(e1), points[i].dot(e2));
    h[i] = points[i].dot(up);
  }
  const auto [hmin_it, hmax_it] = std::minmax_element(h.begin(), h.end());
  const double hmin = *hmin_it, hmax = *hmax_it;

  // Inliers on the circle; `inside` counts the points well inside it (a
  // pole is hollow in the cloud: a circle through a blob is not a pole).
  size_t inside = 0;
  auto inliers_of = [&](const Circle2& c, std::vector<size_t>* idx) {
    idx->clear();
    inside = 0;
    for (size_t i = 0; i < xy.size(); ++i) {
      const double d = (xy[i] - c.center).norm() - c.radius;
      if (std::abs(d) < options.pole_inlier_m) {
        idx->push_back(i);
      } else if (d < -2 * options.pole_inlier_m) {
        ++inside;
      }
    }
  };
  auto hollow = [&](const std::vector<size_t>& idx) {
    return inside <= options.pole_max_inside_fraction * idx.size();
  };
  auto coverage_of = [&](const std::vector<size_t>& idx) {
    const double bin = 0.05;
    const int nbins =
        std::max(1, static_cast<int>(std::ceil((hmax - hmin) / bin)));
    std::vector<char> occupied(nbins, 0);
    for (size_t i : idx) {
      occupied[std::min(nbins - 1, static_cast<int>((h[i] - hmin) / bin))] = 1;
    }
    return std::count(occupied.begin(), occupied.end(), 1) /
           static_cast<double>(nbins);
  };

  std::mt19937_64 rng(options.seed);
  std::uniform_int_distribution<size_t> pick(0, points.size() - 1);
  Circle2 best{};
  size_t best_count = 0;
  std::vector<size_t> idx;
  for (int it = 0; it < options.pole_ransac_iterations; ++it) {
    const size_t a = pick(rng), b = pick(rng), c = pick(rng);
    if (a == b || b == c || a == c) continue;
    Circle2 circle;
    if (!CircleThrough(xy[a], xy[b], xy[c], &circle)) continue;
    if (circle.radius < options.pole_min_radius_m ||
        circle.radius > options.pole_max_radius_m) {
      continue;
    }
    inliers_of(circle, &idx);
    if (idx.size() > best_count && hollow(idx)) {
      best_count = idx.size();
      best = circle;
    }
  }
  if (static_cast<int>(best_count) < options.pole_min_inliers)
    return std::nullopt;
  // Refine: least-squares circle on the inliers, twice.
  for (int round = 0; round < 2; ++round) {
    inliers_of(best, &idx);
    std::vector<Eigen::Vector2d> in;
    for (size_t i : idx) in.push_back(xy[i]);
    Circle2 refined;
    if (!FitCircle(in, &refined)) break;
    best = refined;
  }
  inliers_of(best, &idx);
  if (static_cast<int>(idx.size()) < options.pole_min_inliers || !hollow(idx) ||
      best.radius < options.pole_min_radius_m ||
      best.radius > options.pole_max_radius_m ||
      coverage_of(idx) < options.pole_min_height_coverage) {
    return std::nullopt;
  }
  double mean_h = 0;
  for (size_t i : idx) mean_h += h[i];
  mean_h /= idx.size();
  Pole pole;
  pole.point = best.center.x() * e1 + best.center.y() * e2 + mean_h * up;
  pole.axis = up;
  pole.radius_m = best.radius;
  *num_inliers = idx.size();
  return pole;
}

}  // namespace

std::optional<Pole> DetectVerticalPole(
    const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& up_in,
    const SegmentationOptions& options) {
  options.Check();
  if (points.empty()) return std::nullopt;
  const Eigen::Vector3d up = up_in.normalized();
  double hmin = std::numeric_limits<double>::infinity(), hmax = -hmin;
  for (const Eigen::Vector3d& x : points) {
    hmin = std::min(hmin, x.dot(up));
    hmax = std::max(hmax, x.dot(up));
  }
  // Slabs of pole_detect_slab_m, overlapping by half (see the header).
  const double slab = options.pole_detect_slab_m;
  std::optional<Pole> best;
  size_t best_inliers = 0;
  for (double lo = hmin;; lo += 0.5 * slab) {
    const double hi = lo + slab;
    std::vector<Eigen::Vector3d> in;
    for (const Eigen::Vector3d& x : points) {
      const double h = x.dot(up);
      if (h >= lo && h <= hi) in.push_back(x);
    }
    size_t n = 0;
    std::optional<Pole> pole = DetectPoleInSlab(in, up, options, &n);
    if (pole && n > best_inliers) {
      best = pole;
      best_inliers = n;
    }
    if (hi >= hmax) break;
  }
  return best;
}

std::vector<int> VoxelComponents(const std::vector<Eigen::Vector3d>& points,
                                 double voxel_m, std::vector<size_t>* sizes) {
  std::unordered_map<VoxelKey, int, VoxelHash> voxel_index;
  std::vector<VoxelKey> keys;
  std::vector<int> point_voxel(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const VoxelKey k{static_cast<int64_t>(std::floor(points[i].x() / voxel_m)),
                     static_cast<int64_t>(std::floor(points[i].y() / voxel_m)),
                     static_cast<int64_t>(std::floor(points[i].z() / voxel_m))};
    auto [it, inserted] = voxel_index.emplace(k, static_cast<int>(keys.size()));
    if (inserted) keys.push_back(k);
    point_voxel[i] = it->second;
  }
  std::vector<int> voxel_component(keys.size(), -1);
  int num_components = 0;
  std::vector<int> stack;
  for (size_t v = 0; v < keys.size(); ++v) {
    if (voxel_component[v] >= 0) continue;
    voxel_component[v] = num_components;
    stack.push_back(static_cast<int>(v));
    while (!stack.empty()) {
      const VoxelKey k = keys[stack.back()];
      stack.pop_back();
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz) {
            auto it = voxel_index.find({k.x + dx, k.y + dy, k.z + dz});
            if (it == voxel_index.end() || voxel_component[it->second] >= 0)
              continue;
            voxel_component[it->second] = num_components;
            stack.push_back(it->second);
          }
    }
    ++num_components;
  }
  std::vector<int> component(points.size());
  if (sizes) sizes->assign(num_components, 0);
  for (size_t i = 0; i < points.size(); ++i) {
    component[i] = voxel_component[point_voxel[i]];
    if (sizes) (*sizes)[component[i]]++;
  }
  return component;
}

namespace {

// The height band (of cut_band_m, counted from the pair's first trunk base
// along `up`) that x is in.
long CutBand(const Eigen::Vector3d& x, const Eigen::Vector3d& b0,
             const Eigen::Vector3d& up, const SegmentationOptions& options) {
  return static_cast<long>(std::floor((x - b0).dot(up) / options.cut_band_m));
}

// The cut between two trunks `span` apart, as a fraction of the span from
// the first: `t` are the track coordinates of the points between them
// (0..span). Counts in bins of cut_bin_m, box-smoothed over
// cut_smoothing_m, searched in [cut_search_margin, 1 - cut_search_margin]
// of the span; the centre of the run of minimal bins nearest the midpoint.
// Midway (0.5) when there are fewer than min_points points. `depth`
// (optional): the valley's smoothed density over the mean of the searched
// range (0 = an empty gap; 1 when there is no profile).
double DensityValley(const std::vector<double>& t, double span,
                     const SegmentationOptions& options, int min_points,
                     double* depth = nullptr) {
  if (depth) *depth = 1;
  if (!(span > 0) || static_cast<int>(t.size()) < min_points) {
    return 0.5;
  }
  const int nbins = std::max(1, static_cast<int>(std::ceil(span / options.cut_bin_m)));
  const double bin = span / nbins;
  std::vector<double> count(nbins, 0);
  for (double x : t) {
    count[std::clamp(static_cast<int>(x / bin), 0, nbins - 1)] += 1;
  }
  const int half = std::max(0, static_cast<int>(std::lround(
                                   0.5 * options.cut_smoothing_m / bin)));
  std::vector<double> smooth(nbins, 0);
  for (int i = 0; i < nbins; ++i) {
    double sum = 0;
    int m = 0;
    for (int j = std::max(0, i - half); j <= std::min(nbins - 1, i + half);
         ++j) {
      sum += count[j];
      ++m;
    }
    smooth[i] = sum / m;
  }
  const int lo = std::clamp(
      static_cast<int>(std::ceil(options.cut_search_margin * nbins)), 0,
      nbins - 1);
  const int hi = std::clamp(
      static_cast<int>(std::floor((1 - options.cut_search_margin) * nbins)) - 1,
      lo, nbins - 1);
  double best = std::numeric_limits<double>::infinity(), mean = 0;
  for (int i = lo; i <= hi; ++i) {
    best = std::min(best, smooth[i]);
    mean += smooth[i] / (hi - lo + 1);
  }
  if (depth) *depth = mean > 0 ? best / mean : 1;
  // Runs of minimal bins; the one whose centre is nearest the midpoint.
  double choice = 0.5, choice_gap = std::numeric_limits<double>::infinity();
  for (int i = lo; i <= hi;) {
    if (smooth[i] > best) {
      ++i;
      continue;
    }
    int j = i;
    while (j + 1 <= hi && smooth[j + 1] <= best) ++j;
    const double centre = 0.5 * (i + j + 1) * bin / span;
    if (std::abs(centre - 0.5) < choice_gap) {
      choice_gap = std::abs(centre - 0.5);
      choice = centre;
    }
    i = j + 1;
  }
  return choice;
}

// Follows a detected pole up and down the tree in slices of
// `pole_track_slice_m` along `up`: in each slice the circle is re-fitted
// (least squares) on the points near the predicted circle, and the points
// within radius + margin of the slice's centre are removed. The pole's axis
// is then the least-squares line through the slice centres.
void TrackAndRemovePole(const PointCloud& cloud, const Eigen::Vector3d& up,
                        const SegmentationOptions& options, Pole* pole,
                        std::vector<size_t>* idx, std::vector<int>* labels,
                        size_t* num_removed) {
  Eigen::Vector3d e1, e2;
  HorizontalBasis(up, &e1, &e2);
  const double r = pole->radius_m;
  const double slice = options.pole_track_slice_m;
  const double h0 = pole->point.dot(up);
  const Eigen::Vector2d c0(pole->point.dot(e1), pole->point.dot(e2));
  std::map<long, std::vector<size_t>> slices;  // slice index -> members
  for (size_t j = 0; j < idx->size(); ++j) {
    const double h = cloud.positions[(*idx)[j]].dot(up);
    slices[static_cast<long>(std::floor((h - h0) / slice))].push_back(j);
  }
  std::vector<char> remove(idx->size(), 0);
  std::vector<std::pair<double, Eigen::Vector2d>> centres;
  auto process = [&](long k, Eigen::Vector2d* c) {
    auto it = slices.find(k);
    if (it == slices.end()) return;
    std::vector<Eigen::Vector2d> near;
    std::vector<Eigen::Vector2d> all;
    for (size_t j : it->second) {
      const Eigen::Vector3d& x = cloud.positions[(*idx)[j]];
      const Eigen::Vector2d q(x.dot(e1), x.dot(e2));
      all.push_back(q);
      if (std::abs((q - *c).norm() - r) < 2 * options.pole_inlier_m) {
        near.push_back(q);
      }
    }
    Circle2 fit;
    if (near.size() >= 8 && FitCircle(near, &fit) &&
        std::abs(fit.radius - r) < 0.3 * r &&
        (fit.center - *c).norm() < options.pole_margin_m) {
      *c = fit.center;
      centres.emplace_back(h0 + (k + 0.5) * slice, *c);
    }
    for (size_t n = 0; n < it->second.size(); ++n) {
      if ((all[n] - *c).norm() <= r + options.pole_margin_m) {
        remove[it->second[n]] = 1;
      }
    }
  };
  // The centre predicted for a slice: the least-squares line c(h) of the
  // centres found so far (a plumb pole drifts against "up", which follows
  // the ground slope, by up to 7 cm per metre at 4 degrees; where the crown
  // hides the pole for a few slices, holding the last centre lost the pole
  // above the crown: its top became the "tree height", 31 cm too high on
  // the default row).
  const auto predict = [&](double h, const Eigen::Vector2d& fallback) {
    if (centres.size() < 2) return fallback;
    double mh = 0;
    Eigen::Vector2d mc = Eigen::Vector2d::Zero();
    for (const auto& hc : centres) {
      mh += hc.first;
      mc += hc.second;
    }
    mh /= centres.size();
    mc /= centres.size();
    double shh = 0;
    Eigen::Vector2d shc = Eigen::Vector2d::Zero();
    for (const auto& hc : centres) {
      shh += (hc.first - mh) * (hc.first - mh);
      shc += (hc.first - mh) * (hc.second - mc);
    }
    if (!(shh > 1e-6)) return fallback;
    return Eigen::Vector2d(mc + (h - mh) * shc / shh);
  };
  // Down to the ground first, then up: the centres of the low slices (the
  // pole's foot is rarely hidden) fix the line before it is extrapolated
  // across a crown that hides the pole.
  Eigen::Vector2d c = c0;
  for (long k = -1; k >= slices.begin()->first; --k) {
    c = predict(h0 + (k + 0.5) * slice, c);
    process(k, &c);
  }
  c = predict(h0 + 0.5 * slice, c0);
  for (long k = 0; k <= slices.rbegin()->first; ++k) {
    c = predict(h0 + (k + 0.5) * slice, c);
    process(k, &c);
  }

  std::vector<size_t> kept;
  for (size_t j = 0; j < idx->size(); ++j) {
    if (remove[j]) {
      (*labels)[(*idx)[j]] = kLabelPole;
      ++*num_removed;
    } else {
      kept.push_back((*idx)[j]);
    }
  }
  idx->swap(kept);
  if (centres.size() >= 2) {
    // Least-squares c(h) = a + b (h - mean h).
    double mh = 0;
    Eigen::Vector2d mc = Eigen::Vector2d::Zero();
    for (const auto& [h, cc] : centres) {
      mh += h;
      mc += cc;
    }
    mh /= centres.size();
    mc /= centres.size();
    double shh = 0;
    Eigen::Vector2d shc = Eigen::Vector2d::Zero();
    for (const auto& [h, cc] : centres) {
      shh += (h - mh) * (h - mh);
      shc += (h - mh) * (cc - mc);
    }
    const Eigen::Vector2d b =
        shh > 0 ? Eigen::Vector2d(shc / shh) : Eigen::Vector2d::Zero();
    const Eigen::Vector2d at_h0 = mc + b * (h0 - mh);
    pole->point = at_h0.x() * e1 + at_h0.y() * e2 + h0 * up;
    pole->axis = (up + b.x() * e1 + b.y() * e2).normalized();
  }
}

// --- Wire curves (see the header) ----------------------------------------
// Track coordinates of a wire point: s along the horizontal track, c across
// it, h up.
struct WireNode {
  double s = 0, c = 0, h = 0;
  double weight = 0;                     // number of wire points
  std::vector<Eigen::Vector3d> members;  // their (s, c, h)
};

// Weighted least-squares polynomials c(s), h(s) of degree `degree` (1 or 2)
// of the nodes (sorted by s) with s in [lo, hi], evaluated at s0; a
// constant when the nodes' s spread is under 1 cm. False without nodes.
bool FitWireLine(const std::vector<WireNode>& nodes, double lo, double hi,
                 double s0, double* c, double* h, int degree = 1) {
  Eigen::Matrix3d normal = Eigen::Matrix3d::Zero();
  Eigen::Matrix<double, 3, 2> rhs = Eigen::Matrix<double, 3, 2>::Zero();
  double sw = 0, sx = 0, sxx = 0;
  auto it = std::lower_bound(
      nodes.begin(), nodes.end(), lo,
      [](const WireNode& n, double v) { return n.s < v; });
  for (; it != nodes.end() && it->s <= hi; ++it) {
    const double w = it->weight, x = it->s - s0;
    const Eigen::Vector3d basis(1, x, x * x);
    normal.noalias() += w * basis * basis.transpose();
    rhs.col(0) += w * it->c * basis;
    rhs.col(1) += w * it->h * basis;
    sw += w;
    sx += w * x;
    sxx += w * x * x;
  }
  if (!(sw > 0)) return false;
  if (sxx / sw - (sx / sw) * (sx / sw) < 1e-4) {  // spread under 1 cm
    *c = rhs(0, 0) / sw;
    *h = rhs(0, 1) / sw;
    return true;
  }
  const int n = degree >= 2 ? 3 : 2;
  const Eigen::MatrixXd a = normal.topLeftCorner(n, n);
  const Eigen::MatrixXd coef = a.ldlt().solve(rhs.topRows(n));
  if (!coef.allFinite()) return FitWireLine(nodes, lo, hi, s0, c, h, 1);
  *c = coef(0, 0);
  *h = coef(0, 1);
  return true;
}

// A wire sampled every kWireStep along the track from s0 (NaN: not bridged).
struct WireCurve {
  double s0 = 0;
  std::vector<double> c, h;
  double tube_c = 0, tube_h = 0;  // tube half-axes
};
constexpr double kWireBin = 0.1, kWireStep = 0.02, kWirePieceGap = 0.3;

// Wire points (index, track coordinates) -> bridged wire curves.
std::vector<WireCurve> FitWireCurves(
    const std::vector<Eigen::Vector3d>& wire_points,  // (s, c, h)
    const SegmentationOptions& options) {
  const double tol = options.wire_track_tolerance_m;
  // Nodes: per 0.1 m bin along the track, greedy clusters across and up.
  std::map<int64_t, std::vector<WireNode>> bins;
  for (const Eigen::Vector3d& x : wire_points) {
    std::vector<WireNode>& bin =
        bins[static_cast<int64_t>(std::floor(x.x() / kWireBin))];
    WireNode* node = nullptr;
    for (WireNode& n : bin) {
      if (std::hypot(x.y() - n.c, x.z() - n.h) <= tol) {
        node = &n;
        break;
      }
    }
    if (!node) {
      bin.emplace_back();
      node = &bin.back();
    }
    // Running means.
    node->weight += 1;
    node->s += (x.x() - node->s) / node->weight;
    node->c += (x.y() - node->c) / node->weight;
    node->h += (x.z() - node->h) / node->weight;
    node->members.push_back(x);
  }
  // Pieces: each node, in order along the track, extends the piece whose
  // line over its last metre predicts it best (within tol + 2 % of the
  // gap, gaps up to kWirePieceGap), else starts one.
  std::vector<std::vector<WireNode>> pieces;
  for (auto& [key, bin] : bins) {
    std::sort(bin.begin(), bin.end(),
              [](const WireNode& a, const WireNode& b) { return a.s < b.s; });
    for (WireNode& n : bin) {
      int best = -1;
      double best_d = 1.0;
      for (size_t t = 0; t < pieces.size(); ++t) {
        const WireNode& last = pieces[t].back();
        const double gap = n.s - last.s;
        if (gap > kWirePieceGap) continue;
        double c = last.c, h = last.h;
        FitWireLine(pieces[t], last.s - 1.0, last.s, n.s, &c, &h);
        const double d =
            std::hypot(n.c - c, n.h - h) / (tol + 0.02 * std::max(gap, 0.0));
        if (d <= best_d) {
          best_d = d;
          best = static_cast<int>(t);
        }
      }
      if (best < 0) {
        pieces.emplace_back();
        best = static_cast<int>(pieces.size()) - 1;
      }
      pieces[best].push_back(std::move(n));
    }
  }
  // Bridges across the crowns: one line fitted to the nodes of piece a
  // within 0.5 m of its end and of piece b within 0.5 m of its start; the
  // cost is the largest distance of those nodes from it over tol (no
  // slope is extrapolated, so a short piece seen between two crowns is
  // bridged as well as a long one). The best pairs first, each piece with
  // at most one successor and one predecessor.
  for (auto& nodes : pieces) {
    std::sort(nodes.begin(), nodes.end(),
              [](const WireNode& a, const WireNode& b) { return a.s < b.s; });
  }
  struct Bridge {
    double cost;
    size_t a, b;
  };
  std::sort(pieces.begin(), pieces.end(),
            [](const std::vector<WireNode>& x, const std::vector<WireNode>& y) {
              return x.front().s < y.front().s;
            });
  std::vector<Bridge> bridges;
  std::vector<WireNode> joint;
  for (size_t a = 0; a < pieces.size(); ++a) {
    const WireNode& last = pieces[a].back();
    // Pieces starting after a's end, within the longest gap bridged.
    size_t b = std::upper_bound(pieces.begin(), pieces.end(), last.s,
                                [](double v, const std::vector<WireNode>& y) {
                                  return v < y.front().s;
                                }) -
               pieces.begin();
    for (; b < pieces.size(); ++b) {
      const WireNode& first = pieces[b].front();
      const double gap = first.s - last.s;
      if (gap > options.wire_bridge_max_gap_m) break;
      // At most a 10 % slope between the two ends.
      if (std::hypot(first.c - last.c, first.h - last.h) > tol + 0.1 * gap) {
        continue;
      }
      joint.clear();
      for (const WireNode& n : pieces[a]) {
        if (n.s >= last.s - 0.5) joint.push_back(n);
      }
      for (const WireNode& n : pieces[b]) {
        if (n.s <= first.s + 0.5) joint.push_back(n);
      }
      const double mid = 0.5 * (first.s + last.s);
      double c0, h0, c1, h1;
      FitWireLine(joint, -1e300, 1e300, mid, &c0, &h0);
      FitWireLine(joint, -1e300, 1e300, mid + 1, &c1, &h1);
      double worst = 0;
      for (const WireNode& n : joint) {
        const double x = n.s - mid;
        worst = std::max(worst, std::hypot(n.c - c0 - (c1 - c0) * x,
                                           n.h - h0 - (h1 - h0) * x));
      }
      const double cost = worst / tol;
      if (cost <= 1.0) bridges.push_back({cost, a, b});
    }
  }
  std::sort(bridges.begin(), bridges.end(),
            [](const Bridge& x, const Bridge& y) { return x.cost < y.cost; });
  std::vector<int> next(pieces.size(), -1), prev(pieces.size(), -1);
  for (const Bridge& br : bridges) {
    if (next[br.a] >= 0 || prev[br.b] >= 0) continue;
    next[br.a] = static_cast<int>(br.b);
    prev[br.b] = static_cast<int>(br.a);
  }
  std::vector<std::vector<WireNode>> tracks;
  for (size_t a = 0; a < pieces.size(); ++a) {
    if (prev[a] >= 0) continue;  // chains start at a piece without one
    tracks.emplace_back();
    for (int p = static_cast<int>(a); p >= 0; p = next[p]) {
      for (WireNode& n : pieces[p]) tracks.back().push_back(std::move(n));
    }
  }
  // Curves.
  std::vector<WireCurve> curves;
  for (std::vector<WireNode>& nodes : tracks) {
    std::sort(nodes.begin(), nodes.end(),
              [](const WireNode& a, const WireNode& b) { return a.s < b.s; });
    if (nodes.back().s - nodes.front().s < options.wire_min_length_m) continue;
    WireCurve curve;
    curve.s0 = nodes.front().s;
    const int steps =
        static_cast<int>((nodes.back().s - curve.s0) / kWireStep) + 1;
    curve.c.assign(steps, std::numeric_limits<double>::quiet_NaN());
    curve.h = curve.c;
    size_t right = 0;  // first node with s >= the sample
    for (int k = 0; k < steps; ++k) {
      const double s = curve.s0 + k * kWireStep;
      while (right < nodes.size() && nodes[right].s < s) ++right;
      const double s_left = right > 0 ? nodes[right - 1].s : s;
      const double s_right = right < nodes.size() ? nodes[right].s : s;
      const double gap = s_right - s_left;
      double lo = s - 0.25, hi = s + 0.25;
      int degree = 1;
      if (gap > 2 * kWireBin) {
        // Across a gap: a parabola (a wire's sag) through 0.5 m of wire on
        // either side.
        if (gap > options.wire_bridge_max_gap_m) continue;
        lo = s_left - 0.5;
        hi = s_right + 0.5;
        degree = 2;
      }
      FitWireLine(nodes, lo, hi, s, &curve.c[k], &curve.h[k], degree);
    }
    // Tube: robust spread of the wire's own points about the curve.
    std::vector<double> rc, rh;
    for (const WireNode& n : nodes) {
      for (const Eigen::Vector3d& x : n.members) {
        const int k =
            static_cast<int>(std::lround((x.x() - curve.s0) / kWireStep));
        if (k < 0 || k >= steps || !std::isfinite(curve.c[k])) continue;
        rc.push_back(std::abs(x.y() - curve.c[k]));
        rh.push_back(std::abs(x.z() - curve.h[k]));
      }
    }
    const auto tube = [&](const std::vector<double>& r) {
      return std::clamp(options.wire_tube_sigmas * 1.4826 * UpperMedian(r),
                        options.wire_tube_min_m, options.wire_tube_max_m);
    };
    curve.tube_c = tube(rc);
    curve.tube_h = tube(rh);
    curves.push_back(std::move(curve));
  }
  return curves;
}

}  // namespace

std::vector<bool> DetectWirePoints(const std::vector<Eigen::Vector3d>& positions,
                                   const Eigen::Vector3d& along,
                                   const Eigen::Vector3d& up,
                                   const SegmentationOptions& options,
                                   const std::vector<bool>* candidates,
                                   int* num_wires) {
  options.Check();
  if (num_wires) *num_wires = 0;
  const auto use = [&](size_t i) {
    return positions[i].allFinite() && (!candidates || (*candidates)[i]);
  };
  const double r = options.wire_radius_m, r2 = r * r;
  // Exact fixed-radius search on a hash of cells of size r.
  const auto cell = [r](const Eigen::Vector3d& x) {
    return Eigen::Vector3i(static_cast<int>(std::floor(x.x() / r)),
                           static_cast<int>(std::floor(x.y() / r)),
                           static_cast<int>(std::floor(x.z() / r)));
  };
  const auto key = [](const Eigen::Vector3i& c) {
    return (static_cast<uint64_t>(c.x() & 0x1fffff) << 42) |
           (static_cast<uint64_t>(c.y() & 0x1fffff) << 21) |
           static_cast<uint64_t>(c.z() & 0x1fffff);
  };
  std::unordered_map<uint64_t, std::vector<size_t>> grid;
  for (size_t i = 0; i < positions.size(); ++i) {
    if (use(i)) grid[key(cell(positions[i]))].push_back(i);
  }
  Eigen::Vector3d dir = along - along.dot(up) * up;  // horizontal track
  dir.normalize();
  const double min_cos = std::cos(options.wire_max_angle_deg * M_PI / 180.0);
  std::vector<bool> wire(positions.size(), false);
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> lines;  // centre, dir
  for (size_t i = 0; i < positions.size(); ++i) {
    const Eigen::Vector3d& x = positions[i];
    if (!use(i)) continue;
    const Eigen::Vector3i c = cell(x);
    // Moments of the neighbourhood, relative to x.
    int count = 0;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();
    // A neighbourhood denser than wire_max_neighbors is a surface or a
    // volume (crown, trunk), not a wire: the scan stops there.
    for (int dx = -1; dx <= 1 && count <= options.wire_max_neighbors; ++dx)
      for (int dy = -1; dy <= 1 && count <= options.wire_max_neighbors; ++dy)
        for (int dz = -1; dz <= 1 && count <= options.wire_max_neighbors;
             ++dz) {
          const auto it = grid.find(key(c + Eigen::Vector3i(dx, dy, dz)));
          if (it == grid.end()) continue;
          for (size_t j : it->second) {
            const Eigen::Vector3d d = positions[j] - x;
            if (d.squaredNorm() > r2) continue;
            ++count;
            sum += d;
            outer.noalias() += d * d.transpose();
          }
        }
    if (count < options.wire_min_neighbors + 1 ||
        count > options.wire_max_neighbors) {
      continue;
    }
    const Eigen::Vector3d mean = sum / count;
    const Eigen::Matrix3d cov = outer / count - mean * mean.transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
    const double trace = es.eigenvalues().sum();
    if (!(trace > 0)) continue;
    if (es.eigenvalues()(2) <
        options.wire_min_linearity *
            (es.eigenvalues()(2) + es.eigenvalues()(1))) {
      continue;
    }
    if (std::abs(es.eigenvectors().col(2).dot(dir)) < min_cos) continue;
    wire[i] = true;
    lines.push_back({x + mean, es.eigenvectors().col(2)});
  }
  // The wire points found (seeds) before either extension: the wire curves
  // are fitted to them alone.
  const std::vector<bool> seeds = wire;
  // Into the crowns: the points within wire_extend_tube_m of a detected
  // wire's local line, up to wire_extend_m along it (where the leaves around
  // it hide its linearity; over a low crown's top it would otherwise set
  // the tree's height).
  if (options.wire_extend_m > 0) {
    const double tube2 = options.wire_extend_tube_m * options.wire_extend_tube_m;
    std::vector<bool> extended = wire;
    for (const auto& [p0, d] : lines) {
      for (double s = -options.wire_extend_m; s <= options.wire_extend_m;
           s += r) {
        const Eigen::Vector3i c = cell(p0 + s * d);
        for (int dx = -1; dx <= 1; ++dx)
          for (int dy = -1; dy <= 1; ++dy)
            for (int dz = -1; dz <= 1; ++dz) {
              const auto it = grid.find(key(c + Eigen::Vector3i(dx, dy, dz)));
              if (it == grid.end()) continue;
              for (size_t j : it->second) {
                if (extended[j]) continue;
                const Eigen::Vector3d v = positions[j] - p0;
                const double along_line = v.dot(d);
                if (std::abs(along_line) > options.wire_extend_m) continue;
                if ((v - along_line * d).squaredNorm() <= tube2) {
                  extended[j] = true;
                }
              }
            }
      }
    }
    wire.swap(extended);
  }
  // Through the crowns: the wires tracked along the row and bridged (see
  // the header).
  if (options.wire_bridge_max_gap_m > 0) {
    const Eigen::Vector3d side = up.cross(dir).normalized();
    const auto track = [&](const Eigen::Vector3d& x) {
      return Eigen::Vector3d(x.dot(dir), x.dot(side), x.dot(up));
    };
    std::vector<Eigen::Vector3d> wire_points;
    for (size_t i = 0; i < positions.size(); ++i) {
      if (seeds[i]) wire_points.push_back(track(positions[i]));
    }
    const std::vector<WireCurve> curves = FitWireCurves(wire_points, options);
    if (num_wires) *num_wires = static_cast<int>(curves.size());
    for (size_t i = 0; i < positions.size(); ++i) {
      if (wire[i] || !use(i)) continue;
      const Eigen::Vector3d x = track(positions[i]);
      for (const WireCurve& w : curves) {
        const long k = std::lround((x.x() - w.s0) / kWireStep);
        if (k < 0 || k >= static_cast<long>(w.c.size()) ||
            !std::isfinite(w.c[k])) {
          continue;
        }
        const double dc = (x.y() - w.c[k]) / w.tube_c;
        const double dh = (x.z() - w.h[k]) / w.tube_h;
        if (dc * dc + dh * dh <= 1) {
          wire[i] = true;
          break;
        }
      }
    }
  }
  return wire;
}

namespace {

// The row's track: its up direction (mean ground normal), each tree's
// ground (borrowed from the nearest grounded tree when it has none) and
// trunk base, the trees' order along the row and the horizontal direction
// of each segment between neighbours.
struct RowTrack {
  Eigen::Vector3d up, row_dir;
  std::vector<Plane> ground;
  std::vector<Eigen::Vector3d> base;
  std::vector<size_t> order;             // trees along the row
  std::vector<Eigen::Vector3d> seg_dir;  // order[k] -> order[k + 1]
};

RowTrack MakeRowTrack(const std::vector<TreeSeed>& trees, Segmentation* out) {
  const size_t n = trees.size();
  Segmentation& seg = *out;
  RowTrack track;
  // Row up: mean ground normal.
  Eigen::Vector3d up_sum = Eigen::Vector3d::Zero();
  for (const TreeSeed& t : trees) {
    if (t.ground) up_sum += t.ground->normal.normalized();
  }
  if (up_sum.norm() < 1e-9) {
    throw std::invalid_argument(
        "SegmentTrees: no tree has a local ground plane");
  }
  const Eigen::Vector3d up = up_sum.normalized();
  track.up = up;
  seg.up = up;

  // Ground of each tree (a tree without one borrows the nearest grounded
  // tree's plane, for ground removal and its base only).
  std::vector<Plane>& ground = track.ground;
  ground.resize(n);
  for (size_t i = 0; i < n; ++i) {
    seg.trees[i].id = trees[i].id;
    if (trees[i].ground) {
      ground[i] = *trees[i].ground;
      ground[i].normal.normalize();
      continue;
    }
    seg.trees[i].status = "no_ground";
    double best = std::numeric_limits<double>::infinity();
    for (size_t j = 0; j < n; ++j) {
      if (!trees[j].ground) continue;
      const double d =
          Horizontal(trees[j].trunk_point - trees[i].trunk_point, up).norm();
      if (d < best) {
        best = d;
        ground[i] = *trees[j].ground;
        ground[i].normal.normalize();
      }
    }
  }
  std::vector<Eigen::Vector3d>& base = track.base;
  base.resize(n);
  for (size_t i = 0; i < n; ++i) {
    base[i] = TrunkBase(trees[i], ground[i]);
    seg.trees[i].base = base[i];
  }

  // Track: order along the principal horizontal direction of the bases.
  Eigen::Vector3d e1, e2;
  HorizontalBasis(up, &e1, &e2);
  Eigen::Vector3d& row_dir = track.row_dir;
  row_dir = e1;
  if (n >= 2) {
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (const auto& b : base) mean += Eigen::Vector2d(b.dot(e1), b.dot(e2));
    mean /= n;
    Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
    for (const auto& b : base) {
      const Eigen::Vector2d d = Eigen::Vector2d(b.dot(e1), b.dot(e2)) - mean;
      cov += d * d.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(cov);
    const Eigen::Vector2d v = eig.eigenvectors().col(1);
    row_dir = (v.x() * e1 + v.y() * e2).normalized();
    // Deterministic sense: along the world direction e1 when possible.
    if (row_dir.dot(e1) < -1e-12 ||
        (std::abs(row_dir.dot(e1)) <= 1e-12 && row_dir.dot(e2) < 0)) {
      row_dir = -row_dir;
    }
  }
  std::vector<size_t>& order = track.order;
  order.resize(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return base[a].dot(row_dir) < base[b].dot(row_dir);
  });
  seg.track_order = order;

  // Track segments between neighbours.
  std::vector<Eigen::Vector3d>& seg_dir = track.seg_dir;
  if (n > 1) seg_dir.resize(n - 1);
  for (size_t k = 0; k + 1 < n; ++k) {
    Eigen::Vector3d d = Horizontal(base[order[k + 1]] - base[order[k]], up);
    seg_dir[k] = d.norm() > 1e-9 ? d.normalized() : row_dir;
  }

  return track;
}

// Points within ground_band_m above the local ground of the nearest trunk
// are ground; returns which points are above it.
std::vector<bool> LabelGround(const PointCloud& cloud, const RowTrack& track,
                              const SegmentationOptions& options,
                              Segmentation* out) {
  const size_t n = track.base.size();
  const Eigen::Vector3d& up = track.up;
  const std::vector<Plane>& ground = track.ground;
  const std::vector<Eigen::Vector3d>& base = track.base;
  Segmentation& seg = *out;
  // Ground first: the local ground of the nearest trunk.
  std::vector<bool> above_ground(cloud.size(), false);
  for (size_t p = 0; p < cloud.size(); ++p) {
    const Eigen::Vector3d& x = cloud.positions[p];
    size_t nearest = 0;
    double nearest_d = std::numeric_limits<double>::infinity();
    for (size_t i = 0; i < n; ++i) {
      const double d = Horizontal(x - base[i], up).squaredNorm();
      if (d < nearest_d) {
        nearest_d = d;
        nearest = i;
      }
    }
    if (ground[nearest].SignedDistance(x) < options.ground_band_m) {
      seg.labels[p] = kLabelGround;
      ++seg.num_ground_points;
    } else {
      above_ground[p] = true;
    }
  }
  return above_ground;
}

// Where each pair of neighbouring trunks is cut (fraction of the way from
// the first), for the whole pair and per height band.
struct PairCuts {
  std::vector<double> fraction;
  std::vector<std::map<long, double>> band;  // pair -> height band -> cut
};

PairCuts FindPoleAndCutBetweenTrunks(const PointCloud& cloud,
                                     const std::vector<TreeSeed>& trees,
                                     const RowTrack& track,
                                     const std::vector<bool>& above_ground,
                                     const std::vector<bool>& wire,
                                     const SegmentationOptions& options,
                                     Segmentation* out) {
  const size_t n = track.base.size();
  const Eigen::Vector3d& up = track.up;
  const std::vector<Plane>& ground = track.ground;
  const std::vector<Eigen::Vector3d>& base = track.base;
  const std::vector<size_t>& order = track.order;
  const std::vector<Eigen::Vector3d>& seg_dir = track.seg_dir;
  Segmentation& seg = *out;
  PairCuts cuts;
  // Between each pair of neighbouring trunks: a trellis pole standing there
  // (found and tracked as in a tree, see the header), removed before the
  // assignment (a pole in the gap leans across the cutting plane in the
  // row's frame, and the tree that got its top without its foot kept it:
  // +23 % hull and a top above every camera on the default row); then where
  // the cutting plane crosses the track: at the valley of the point density
  // (see the header; without the pole, whose tall narrow peak hid the gap
  // between the crowns beside it), else midway.
  std::vector<double>& cut_fraction = cuts.fraction;
  cut_fraction.assign(n > 1 ? n - 1 : 0, 0.5);
  // pair -> height band -> cut fraction (only bands with enough points)
  std::vector<std::map<long, double>>& band_cut = cuts.band;
  band_cut.resize(n > 1 ? n - 1 : 0);
  const bool poles_between = options.remove_pole && options.detect_pole;
  for (size_t k = 0; k + 1 < n; ++k) {
    if (!options.cut_at_density_valley && !poles_between) break;
    const Eigen::Vector3d& b0 = base[order[k]];
    const double span =
        Horizontal(base[order[k + 1]] - b0, up).dot(seg_dir[k]);
    const Eigen::Vector3d across = up.cross(seg_dir[k]).normalized();
    std::vector<size_t> strip;
    for (size_t p = 0; p < cloud.size(); ++p) {
      // (seg.labels holds kLabelPole only for the poles found here so far.)
      if (!above_ground[p] || seg.labels[p] == kLabelPole ||
          (!wire.empty() && wire[p])) {
        continue;
      }
      const Eigen::Vector3d d = Horizontal(cloud.positions[p] - b0, up);
      const double along = d.dot(seg_dir[k]);
      if (along < 0 || along > span || std::abs(d.dot(across)) > 0.5 * span) {
        continue;
      }
      strip.push_back(p);
    }
    if (poles_between) {
      const double r_in = std::max(
          {options.pole_min_distance_m,
           trees[order[k]].trunk_radius_m.value_or(0.0) + 0.03,
           trees[order[k + 1]].trunk_radius_m.value_or(0.0) + 0.03});
      std::vector<Eigen::Vector3d> band;
      for (size_t p : strip) {
        const Eigen::Vector3d& x = cloud.positions[p];
        const double h = ground[order[k]].SignedDistance(x);
        if (h < options.pole_search_min_height_m ||
            h > options.pole_search_max_height_m) {
          continue;
        }
        const double along = Horizontal(x - b0, up).dot(seg_dir[k]);
        if (along >= r_in && along <= span - r_in) band.push_back(x);
      }
      std::optional<Pole> pole = DetectVerticalPole(band, up, options);
      if (pole) {
        size_t removed = 0;
        TrackAndRemovePole(cloud, up, options, &*pole, &strip, &seg.labels,
                           &removed);
        // Reported with the nearer tree.
        const double at = Horizontal(pole->point - b0, up).dot(seg_dir[k]);
        TreeSegment& ts = seg.trees[order[at <= 0.5 * span ? k : k + 1]];
        ts.pole = pole;
        ts.pole_detected = true;
        ts.num_pole_points += removed;
      }
    }
    if (options.cut_at_density_valley) {
      std::vector<double> t;
      t.reserve(strip.size());
      for (size_t p : strip) {
        t.push_back(Horizontal(cloud.positions[p] - b0, up).dot(seg_dir[k]));
      }
      cut_fraction[k] = DensityValley(t, span, options, options.cut_min_points);
      // Per height band: the valley of the band's own points (see the
      // header); bands with too few points keep the pair's cut.
      if (options.cut_band_m > 0) {
        std::map<long, std::vector<double>> bands;
        for (size_t j = 0; j < strip.size(); ++j) {
          bands[CutBand(cloud.positions[strip[j]], b0, up, options)].push_back(
              t[j]);
        }
        for (const auto& [band, tb] : bands) {
          if (static_cast<int>(tb.size()) < options.cut_band_min_points) {
            continue;
          }
          double depth = 1;
          const double cut = DensityValley(tb, span, options,
                                           options.cut_band_min_points, &depth);
          if (depth <= options.cut_band_max_valley_depth) {
            band_cut[k][band] = cut;
          }
        }
      }
    }
  }

  return cuts;
}

// A tree's region: the cutting planes (point, normal along the track)
// before and after it, its along / across directions and half-lengths.
struct Region {
  Eigen::Vector3d before_point, before_normal, after_point, after_normal;
  Eigen::Vector3d along, across;
  double d_before = 0, d_after = 0;
};

std::vector<Region> CutRegions(const RowTrack& track,
                               const std::vector<double>& cut_fraction,
                               const SegmentationOptions& options,
                               Segmentation* out) {
  const size_t n = track.base.size();
  const Eigen::Vector3d& up = track.up;
  const Eigen::Vector3d& row_dir = track.row_dir;
  const std::vector<Eigen::Vector3d>& base = track.base;
  const std::vector<size_t>& order = track.order;
  const std::vector<Eigen::Vector3d>& seg_dir = track.seg_dir;
  Segmentation& seg = *out;
  std::vector<Region> region(n);
  for (size_t k = 0; k < n; ++k) {
    Region& r = region[order[k]];
    const Eigen::Vector3d& b = base[order[k]];
    if (n == 1) {
      r.along = row_dir;
      r.d_before = r.d_after = options.end_half_length_m > 0
                                   ? options.end_half_length_m
                                   : options.single_tree_half_length_m;
      r.before_normal = r.after_normal = row_dir;
      r.before_point = b - r.d_before * row_dir;
      r.after_point = b + r.d_after * row_dir;
    } else {
      if (k + 1 < n) {
        r.after_normal = seg_dir[k];
        r.after_point = b + cut_fraction[k] * Horizontal(
                                                  base[order[k + 1]] - b, up);
        r.d_after = Horizontal(r.after_point - b, up).dot(r.after_normal);
      }
      if (k > 0) {
        r.before_normal = seg_dir[k - 1];
        const Eigen::Vector3d& prev = base[order[k - 1]];
        r.before_point = prev + cut_fraction[k - 1] * Horizontal(b - prev, up);
        r.d_before = Horizontal(b - r.before_point, up).dot(r.before_normal);
      }
      // End trees mirror half the spacing to their neighbour (not the
      // valley cut, which the neighbour's crown placed).
      if (k == 0) {
        r.d_before =
            options.end_half_length_m > 0
                ? options.end_half_length_m
                : 0.5 * Horizontal(base[order[1]] - b, up).dot(seg_dir[0]);
        r.before_normal = r.after_normal;
        r.before_point = b - r.d_before * r.before_normal;
      }
      if (k + 1 == n) {
        r.d_after =
            options.end_half_length_m > 0
                ? options.end_half_length_m
                : 0.5 * Horizontal(b - base[order[k - 1]], up)
                            .dot(seg_dir[k - 1]);
        r.after_normal = r.before_normal;
        r.after_point = b + r.d_after * r.after_normal;
      }
      r.along = (r.before_normal + r.after_normal).normalized();
    }
    r.across = up.cross(r.along).normalized();
    TreeSegment& ts = seg.trees[order[k]];
    ts.along = r.along;
    ts.half_length_before_m = r.d_before;
    ts.half_length_after_m = r.d_after;
  }

  return region;
}

// Every point above the ground to the tree whose region holds it (wires
// labelled as such; the half-cylinders catch what the cuboids miss).
void AssignPoints(const PointCloud& cloud, const RowTrack& track,
                  const std::vector<Region>& region, const PairCuts& cuts,
                  const std::vector<bool>& above_ground,
                  const std::vector<bool>& wire,
                  const SegmentationOptions& options, Segmentation* out) {
  const size_t n = track.base.size();
  const Eigen::Vector3d& up = track.up;
  const std::vector<Eigen::Vector3d>& base = track.base;
  const std::vector<size_t>& order = track.order;
  const std::vector<std::map<long, double>>& band_cut = cuts.band;
  Segmentation& seg = *out;
  // The cutting plane's point at x's height band: the band's own cut where
  // the pair has one, else the pair's (the region's plane). End trees'
  // outer planes have no pair.
  std::vector<size_t> rank(n);
  for (size_t k = 0; k < n; ++k) rank[order[k]] = k;
  auto CutPoint = [&](const Region& r, bool before, const Eigen::Vector3d& x,
                      size_t tree) -> Eigen::Vector3d {
    const Eigen::Vector3d& plane_point = before ? r.before_point : r.after_point;
    const size_t k = rank[tree];
    if (before ? k == 0 : k + 1 == n) return plane_point;
    const size_t pair = before ? k - 1 : k;
    const Eigen::Vector3d& b0 = base[order[pair]];
    const auto it = band_cut[pair].find(CutBand(x, b0, up, options));
    if (it == band_cut[pair].end()) return plane_point;
    return b0 + it->second * Horizontal(base[order[pair + 1]] - b0, up);
  };

  // Assign every point.
  const double kSqrt2 = std::sqrt(2.0);
  for (size_t p = 0; p < cloud.size(); ++p) {
    if (!above_ground[p] || seg.labels[p] == kLabelPole) continue;
    const Eigen::Vector3d& x = cloud.positions[p];
    if (!wire.empty() && wire[p]) {
      seg.labels[p] = kLabelWire;
      ++seg.num_wire_points;
      continue;
    }
    int owner = -1;
    for (size_t i = 0; i < n && owner < 0; ++i) {
      const Region& r = region[i];
      if ((x - CutPoint(r, true, x, i)).dot(r.before_normal) < 0) continue;
      if ((x - CutPoint(r, false, x, i)).dot(r.after_normal) >= 0) continue;
      const double half_width =
          options.cuboid_half_width_m > 0
              ? options.cuboid_half_width_m
              : ((x - base[i]).dot(r.along) < 0 ? r.d_before : r.d_after);
      if (std::abs((x - base[i]).dot(r.across)) > half_width) continue;
      owner = static_cast<int>(i);
    }
    if (owner < 0 && options.use_half_cylinders) {
      double best = std::numeric_limits<double>::infinity();
      for (size_t i = 0; i < n; ++i) {
        const Region& r = region[i];
        const Eigen::Vector3d off = Horizontal(x - base[i], up);
        const double d_s = off.dot(r.along) < 0 ? r.d_before : r.d_after;
        const double dist = off.norm();
        if (dist <= kSqrt2 * d_s && dist < best) {
          best = dist;
          owner = static_cast<int>(i);
        }
      }
    }
    seg.labels[p] = owner >= 0 ? owner : kLabelUnassigned;
  }
}

// One tree's points after the assignment: its trellis pole (given, or
// detected and tracked) and its small components removed.
void FinishTree(const PointCloud& cloud, const std::vector<TreeSeed>& trees,
                const RowTrack& track, size_t i,
                const SegmentationOptions& options, std::vector<size_t>* points,
                Segmentation* out) {
  const Eigen::Vector3d& up = track.up;
  const std::vector<Plane>& ground = track.ground;
  Segmentation& seg = *out;
  TreeSegment& ts = seg.trees[i];
  std::vector<size_t>& idx = *points;
  if (options.remove_pole) {
    std::optional<Pole> pole = trees[i].pole;
    bool detected = false;  // here (a pole between trunks was found above)
    if (!pole && options.detect_pole) {
      const double r_in = std::max(
          options.pole_min_distance_m,
          trees[i].trunk_radius_m ? *trees[i].trunk_radius_m + 0.03 : 0.0);
      std::vector<Eigen::Vector3d> band;
      for (size_t p : idx) {
        const Eigen::Vector3d& x = cloud.positions[p];
        const double h = ground[i].SignedDistance(x);
        if (h < options.pole_search_min_height_m ||
            h > options.pole_search_max_height_m)
          continue;
        const double r =
            OffsetFromAxis(x, trees[i].trunk_point, trees[i].trunk_axis, up)
                .norm();
        if (r >= r_in &&
            r <= options.pole_max_distance_m + options.pole_max_radius_m +
                     options.pole_inlier_m) {
          band.push_back(x);
        }
      }
      pole = DetectVerticalPole(band, up, options);
      if (pole) {
        // The annulus' outer edge bounds the pole's centre (its inner
        // edge keeps the trunk out of the search).
        const double c = OffsetFromAxis(pole->point, trees[i].trunk_point,
                                        trees[i].trunk_axis, up)
                             .norm();
        if (c > options.pole_max_distance_m) pole.reset();
      }
      detected = pole.has_value();
      ts.pole_detected = ts.pole_detected || detected;
    }
    if (pole && !detected) {
      // Given pole: a straight line.
      const Eigen::Vector3d axis = pole->axis.normalized();
      const double limit = pole->radius_m + options.pole_margin_m;
      std::vector<size_t> kept;
      for (size_t p : idx) {
        const Eigen::Vector3d d = cloud.positions[p] - pole->point;
        if ((d - d.dot(axis) * axis).norm() <= limit) {
          seg.labels[p] = kLabelPole;
          ++ts.num_pole_points;
        } else {
          kept.push_back(p);
        }
      }
      idx.swap(kept);
      ts.pole = pole;
    } else if (pole) {
      // Detected pole: tracked slice by slice (poles stand plumb while the
      // frame's "up" follows the ground, and they may lean), see header.
      TrackAndRemovePole(cloud, up, options, &*pole, &idx, &seg.labels,
                         &ts.num_pole_points);
      ts.pole = pole;
    }
  }
  if (options.remove_small_components && !idx.empty()) {
    std::vector<Eigen::Vector3d> pts;
    pts.reserve(idx.size());
    for (size_t p : idx) pts.push_back(cloud.positions[p]);
    std::vector<size_t> sizes;
    const std::vector<int> comp =
        VoxelComponents(pts, options.component_voxel_m, &sizes);
    const size_t largest = *std::max_element(sizes.begin(), sizes.end());
    const double min_size = options.min_component_fraction * largest;
    std::vector<size_t> kept;
    for (size_t j = 0; j < idx.size(); ++j) {
      if (sizes[comp[j]] >= min_size) {
        kept.push_back(idx[j]);
      } else {
        seg.labels[idx[j]] = kLabelSmallComponent;
        ++ts.num_small_component_points;
      }
    }
    for (size_t s : sizes) ts.num_components_removed += s < min_size;
    idx.swap(kept);
  }
  ts.point_indices = idx;
  if (ts.status == "ok" && idx.empty()) ts.status = "no_points";
}

}  // namespace

Segmentation SegmentTrees(const PointCloud& cloud,
                          const std::vector<TreeSeed>& trees,
                          const SegmentationOptions& options) {
  options.Check();
  const size_t n = trees.size();
  Segmentation seg;
  seg.labels.assign(cloud.size(), kLabelUnassigned);
  seg.trees.resize(n);
  if (n == 0) return seg;

  const RowTrack track = MakeRowTrack(trees, &seg);
  std::vector<bool> above_ground = LabelGround(cloud, track, options, &seg);
  // Wires, on the whole cloud above the ground (they cross every segment).
  std::vector<bool> wire;
  if (options.remove_wires) {
    wire = DetectWirePoints(cloud.positions, track.row_dir, track.up, options,
                            &above_ground, &seg.num_wires);
  }
  const PairCuts cuts = FindPoleAndCutBetweenTrunks(
      cloud, trees, track, above_ground, wire, options, &seg);
  const std::vector<Region> region =
      CutRegions(track, cuts.fraction, options, &seg);
  AssignPoints(cloud, track, region, cuts, above_ground, wire, options, &seg);
  // Per tree: pole, then small components.
  std::vector<std::vector<size_t>> members(n);
  for (size_t p = 0; p < cloud.size(); ++p) {
    if (seg.labels[p] >= 0) members[seg.labels[p]].push_back(p);
  }
  for (size_t i = 0; i < n; ++i) {
    FinishTree(cloud, trees, track, i, options, &members[i], &seg);
  }
  return seg;
}

}  // namespace treemorph
