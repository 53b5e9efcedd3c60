#pragma once

// Canopy volume of one segmented tree (Sec. "Canopy Volume" and the
// Experiments: "Canopy volumes estimated by alpha shape versus the alpha
// radius", "Mean canopy volume ... using different models"):
//  * the alpha-shape volume (alpha_shape.h; the paper's radius 0.8 m is CGAL
//    alpha 0.64 m^2), at a fixed radius or at the radius chosen
//    automatically (SelectAlphaRadius below);
//  * the convex-hull volume (the limit of the alpha shape for radius -> inf);
//  * the horticultural cylinder model (CylinderModel below), which the paper
//    reports to overestimate the canopy;
//  * the volume-vs-alpha-radius curve;
//  * the canopy width along and across the row.
//
// Frames: points in the merged world frame (metres). `up` is the unit upward
// normal of the tree's local ground plane; `along` the unit row-track
// direction at the tree (horizontal, i.e. perpendicular to `up`).

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/geometry.h"
#include "morphology/alpha_shape.h"

namespace treemorph {

// One sample of the volume-vs-alpha-radius curve.
struct AlphaCurvePoint {
  double radius_m = 0;
  double volume_m3 = 0;
  int num_components = 0;
  int num_voids = 0;
  double void_volume_m3 = 0;
};

// Radii for the curve: `num_steps` values from `min_radius_m` to
// `max_radius_m`, geometrically spaced (log_spacing) or evenly.
struct AlphaCurveOptions {
  double min_radius_m = 0.05;
  double max_radius_m = 2.0;
  int num_steps = 40;
  bool log_spacing = true;
  void Check() const;  // std::invalid_argument naming the field
  std::vector<double> Radii() const;
};

std::vector<AlphaCurvePoint> VolumeCurve(const AlphaShape& shape,
                                         const AlphaCurveOptions& options);

// Automatic alpha radius, the paper's rule ("The best value of alpha radius
// should represent a canopy model without holes and produce the smallest
// volume"): the SMALLEST radius at which the alpha shape is
//  (a) one solid: its largest face-connected component holds at least
//      `min_main_component_fraction` of the alpha-shape volume,
//  (b) without interior holes: the enclosed voids (non-interior cells not
//      face-connected to the outside) hold at most `max_void_fraction` of the
//      enclosed volume (alpha volume + void volume), and
//  (c) covering the canopy: at least `min_point_coverage` of the (distinct)
//      points are vertices of the shape.
// The radii of `curve` are scanned in increasing order; the first radius
// that satisfies (a)-(c) is then refined by `refine_iterations` bisection
// steps between it and the previous (failing) radius. Since the volume is
// monotone in the radius, the smallest passing radius is also the
// smallest-volume hole-free shape. The rule does not look for the "turning
// area" of the curve itself; the paper's fixed 0.8 m was read from it and is
// available as the fixed mode (AlphaSelectionOptions::fixed_radius_m).
struct AlphaSelectionOptions {
  // > 0: use this radius (the paper: 0.8 m), no search.
  double fixed_radius_m = 0.0;
  AlphaCurveOptions curve;
  double min_main_component_fraction = 0.99;
  double max_void_fraction = 0.001;
  double min_point_coverage = 0.98;
  int refine_iterations = 8;
  void Check() const;
};

struct AlphaSelection {
  std::optional<double> radius_m;  // nullopt: no radius in range passed
  std::string status = "ok";       // "ok", "fixed", "no_hole_free_radius"
  AlphaShapeTopology topology;     // at radius_m (or at the largest radius)
};

AlphaSelection SelectAlphaRadius(const AlphaShape& shape,
                                 const AlphaSelectionOptions& options);

// Whether a topology passes (a)-(c) of SelectAlphaRadius.
bool IsHoleFreeSolid(const AlphaShapeTopology& t,
                     const AlphaSelectionOptions& options);

// Canopy width along and across the row: the extent of the canopy points
// projected on `along` and on the horizontal perpendicular up x along.
// With lower_percentile > 0 the extent is between the lower and the
// (100 - lower) percentiles (robust to stray points); 0 = full extent (the
// tape measure of the paper's field ground truth).
struct CanopyWidthOptions {
  double lower_percentile = 0.0;  // in [0, 50)
  void Check() const;
};

struct CanopyWidth {
  double along_m = 0;
  double across_m = 0;
};

CanopyWidth MeasureCanopyWidth(const std::vector<Eigen::Vector3d>& canopy,
                               const Eigen::Vector3d& up,
                               const Eigen::Vector3d& along,
                               const CanopyWidthOptions& options = {});

// The horticultural cylinder model of a canopy: a cylinder whose axis is the
// ground normal, whose diameter is the mean canopy width
// D = (width_along + width_across) / 2, and whose height is the canopy depth
// H = (highest canopy point - lowest canopy point) measured along `up`
// (canopy base to top). V = pi / 4 * D^2 * H. It ignores the rounding of
// the crown, so it overestimates it (a ball of diameter D gives
// pi D^3 / 4 = 1.5 x the ball's volume), as the paper's Table shows.
struct CylinderModel {
  double diameter_m = 0;
  double height_m = 0;
  double volume_m3 = 0;
};

CylinderModel MeasureCylinderModel(const std::vector<Eigen::Vector3d>& canopy,
                                   const Eigen::Vector3d& up,
                                   const Eigen::Vector3d& along,
                                   const CanopyWidthOptions& options = {});

// Canopy base: the tree's points split into canopy (above the base) and the
// trunk below. Heights are signed distances to the local ground plane.
// "Off-trunk" points are those farther than `min_radius_m` from the trunk
// axis (horizontally, i.e. perpendicular to the ground normal). Their
// heights are binned in `bin_m` slices; walking down from the highest
// occupied slice, the canopy base is the bottom of the lowest slice reached
// before a run of empty slices at least `max_gap_m` deep (weeds and the
// pole's foot below a gap are not canopy). The walk starts at the highest
// run of slices (runs are separated by such gaps) that holds at least
// `min_run_share` of the off-trunk points: on `default-s1` (session 11) 260
// stray points of 17,000 above a 15 cm gap put one tree's base at 2.7 m
// and its hull at -99 %. Documented failure: a tree whose
// canopy touches the ground has its base at the ground band.
// With the points' colours (and `use_foliage_colour`), a slice counts only
// when at least `foliage_min_share` of its off-trunk points are foliage:
// excess green (2G - R - B) / (R + G + B) >= `foliage_min_excess_green`
// (Woebbecke et al. 1995). Bare scaffold branches below the leaves are bark
// coloured, and counted as canopy they took a crown's hull down to them:
// +10 % of one tree's hull on the default row, seed 2. A tree with under
// `foliage_min_tree_share` foliage among its off-trunk points (leafless,
// or a cloud without colour) is sliced without the colour test.
struct CanopyBaseOptions {
  double min_radius_m = 0.15;
  double bin_m = 0.05;
  double max_gap_m = 0.15;
  bool use_foliage_colour = true;
  double foliage_min_excess_green = 0.1;
  double foliage_min_share = 0.25;
  double foliage_min_tree_share = 0.2;
  double min_run_share = 0.1;
  void Check() const;
};

// Excess-green index of a colour, in [-1, 2]; 0 for black.
double ExcessGreen(const std::array<uint8_t, 3>& rgb);

// nullopt when no point is off the trunk. `colors` (optional): one per
// point.
std::optional<double> DetectCanopyBase(
    const std::vector<Eigen::Vector3d>& points, const Plane& ground,
    const Eigen::Vector3d& trunk_point, const Eigen::Vector3d& trunk_axis,
    const CanopyBaseOptions& options = {},
    const std::vector<std::array<uint8_t, 3>>* colors = nullptr);

}  // namespace treemorph
