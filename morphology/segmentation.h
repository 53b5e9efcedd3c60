#pragma once

// Per-tree segmentation of the merged two-sided model (Sec. "Canopy Volume"
// and "Tree Height"): local grounds removed, the row track from the trunks,
// cutting planes perpendicular to the track, each tree = union of its cuboid
// and two half-cylinders of radius R_s = sqrt(2) d_s, the trellis pole near
// the trunk segmented out, small isolated components removed.
//
// Frame: everything in the merged world frame, metres. "Up" is each tree's
// local ground normal; the track and the top view use the mean of the trees'
// ground normals ("row up"); horizontal = perpendicular to row up.
//
// Geometry of one tree s (top view, trunk base b_s = trunk axis meets the
// local ground plane):
//  * Track: the polyline through the trunk bases, ordered along the row's
//    principal horizontal direction. The cutting plane between neighbours
//    s and s+1 is vertical and perpendicular to the segment b_s -> b_{s+1}.
//    Where it crosses the segment follows the paper ("based on 3D points
//    distribution", after Bargoti et al. 2015): at the valley of the point
//    density between the two trunks. The points above the ground band
//    (wires excluded, and a trellis pole found between the trunks as below:
//    its tall narrow peak hid the gap between two crowns beside it) within
//    half the span of the segment across it are
//    counted in bins of `cut_bin_m` along it, box-smoothed over
//    `cut_smoothing_m`; the cut is the centre of the run of minimal bins
//    (nearest the midpoint) in [cut_search_margin, 1 - cut_search_margin]
//    of the span. Midway when `cut_at_density_valley` is off or fewer than
//    `cut_min_points` points lie between the trunks. Neighbouring crowns
//    interleave in height: a lobe of one reaches under or over the other's
//    (row30, seed 1: T-06's lobe at 1.0-1.4 m comes to 0.34 m from T-05's
//    trunk, T-05's crown at 1.6-2.2 m reaches 0.56 m; no vertical plane
//    parts them, and T-05's hull was +35 % with the ground-truth poses).
//    So, with `cut_band_m` > 0, the same valley is searched again in each
//    height band of that size (heights along up from the pair's first trunk
//    base) that holds at least `cut_band_min_points` of the strip's points,
//    and a point is cut by its band's plane; a band with fewer points keeps
//    the pair's. The cuboids' and half-cylinders' d_s stay the pair's. (Midway, a small crown
//    beside a large one took the large one's overhang: 19 cm of the
//    neighbour's crown, +85 % hull, on the default row.) End trees get a
//    mirrored plane half the spacing to their neighbour beyond their trunk
//    (or at `end_half_length_m` when > 0; a row of one tree uses
//    `single_tree_half_length_m`).
//  * Cuboid: between the tree's two cutting planes, within d_s of the track
//    line through b_s (horizontal distance across the row; d_s of the half,
//    before or after the trunk, the point is in), from the ground band up:
//    in the top view each half is the square whose far corners (+-d_s,
//    +-d_s) the half-cylinder of radius sqrt(2) d_s passes through, as in
//    the paper's figure. `cuboid_half_width_m` > 0 fixes the half-width
//    instead. (A wider cuboid takes the weeds and clutter of the alleys
//    into the tree: with 2.5 m the convex hulls of the default synthetic
//    row were 183 % too large on average.)
//  * Half-cylinders: on each side of the trunk (towards each cutting plane)
//    the half-disc centred at b_s of radius R_s = sqrt(2) d_s, where d_s is
//    the horizontal distance from b_s to that side's cutting plane; it
//    passes through the cuboid's corners (+-d_s, +-d_s) and reaches past the
//    cutting plane by (sqrt(2) - 1) d_s near the track.
//  * Overlaps, decided deterministically: a point inside a tree's cuboid
//    belongs to that tree (cuboids are disjoint); a point in no cuboid but in
//    one or more half-cylinders belongs to the tree with the nearest trunk
//    (horizontal distance; ties to the lower index). So the half-cylinders
//    keep the crown that overhangs across the row beyond the cuboid's width
//    and beyond the row's ends.
//  * Ground: a point whose signed distance to the local ground plane of the
//    nearest trunk is below `ground_band_m` is ground (removed).
//  * Pole: either given (a vertical line near the trunk) or detected by
//    RANSAC of a vertical circle (3-point circle in the horizontal plane)
//    on the points of the tree at heights [pole_search_min_height_m,
//    pole_search_max_height_m] at least pole_min_distance_m (and the
//    trunk radius + 3 cm) from the trunk axis, whose circle centre is at
//    most pole_max_distance_m from it. The points searched reach one
//    pole_max_radius_m + pole_inlier_m beyond that, so a pole near the
//    limit is fitted on its whole arc: cut at the limit, the end pole of
//    the 4-tree row (0.6 m out) came out with a 2.7 cm radius for its 5 cm
//    and its uncut half stayed in the tree. Refined by an algebraic
//    least-squares circle fit; accepted when the inliers cover
//    `pole_min_height_coverage` of the height slab and the circle is hollow
//    (few points inside it). The circle is sought in slabs of
//    `pole_detect_slab_m` (overlapping by half; the slab with the most
//    inliers wins), not in the whole band: a row's end post leans outwards
//    (4 degrees in the synthetic rows), which moves its centre 3.5 cm over
//    the 0.5 m band, far more than `pole_inlier_m`, and it was not found. A given pole is a straight line: the tree's
//    points within (radius + pole_margin_m) of it are removed. A detected
//    pole is tracked through the whole tree in slices of
//    `pole_track_slice_m` along up (re-fitting the circle near the predicted
//    one in each slice, as poles stand plumb while "up" follows the ground,
//    and may lean), removing the points within radius + margin of each
//    slice's centre; its reported axis is the line through the centres.
//  * Trellis wires (not in the paper; they run along the row through every
//    segment, and their points outside the crowns stretched each tree's
//    hull to the full segment length: the default synthetic row's hulls
//    came out twice their true volume): a point whose neighbours within
//    `wire_radius_m` (at least `wire_min_neighbors`, at most
//    `wire_max_neighbors`) are spread along one
//    line (largest covariance eigenvalue >= `wire_min_linearity` of the sum
//    of the two largest) that is within `wire_max_angle_deg` of the row's
//    horizontal track direction is a wire point, removed before the
//    assignment. The sum of the two largest, not the trace: in a fused
//    cloud a wire 2 m from the camera is a ribbon (its depth smeared along
//    the viewing rays), measured on the default row at 0.64-0.81 of the two
//    largest; crown neighbourhoods are at 0.56 (median), 0.67 (90 %).
//    Inside a crown the leaves around a wire make its neighbourhood not
//    linear, and a wire passing under or through a crown stayed in it (on
//    the default row, seed 2, 117 and 254 wire points hung below two crowns
//    and took their hulls 10-20 % over the truth). So the wire points are
//    tracked along the row and the wires bridged through the crowns:
//    the wire points are grouped in 0.1 m bins along the track and, in each,
//    into nodes of `wire_track_tolerance_m` across and up; the nodes, in
//    order along the track, extend the wire whose line (fitted over its last
//    metre) predicts them within wire_track_tolerance_m (+2 % of the gap),
//    or start a new one (the two sides' images of one wire, a few cm apart
//    after merging, are two wires). A wire spanning `wire_min_length_m` is a
//    curve: at every 2 cm along it, the weighted line of its nodes within
//    0.25 m, or, across a gap of at most `wire_bridge_max_gap_m` (a crown),
//    the weighted parabola (its sag) of its nodes within 0.5 m of both ends
//    of the gap. The points within
//    an elliptic tube around the curve go: its half-axes across and up are
//    `wire_tube_sigmas` robust standard deviations of the wire's own points
//    about the curve, within [`wire_tube_min_m`, `wire_tube_max_m`] (a wire
//    is a ribbon across the row in a fused cloud). A wire passing over a low
//    crown set its height otherwise (+8.8 cm on the default row). A branch
//    growing horizontally along the row would be removed (documented
//    failure), and leaves touching a wire lose the points in its tube.
//  * Small isolated components: the tree's remaining points are voxelised
//    (`component_voxel_m`); voxels are 26-connected; components with fewer
//    than `min_component_fraction` of the largest component's points are
//    removed.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/geometry.h"

namespace treemorph {

// A merged point cloud: positions, optional colours and per-point side
// (0 = front, 1 = back, -1 = unknown); colours/sides empty when unknown.
struct PointCloud {
  std::vector<Eigen::Vector3d> positions;
  std::vector<std::array<uint8_t, 3>> colors;
  std::vector<int8_t> sides;
  size_t size() const { return positions.size(); }
};

// A vertical pole (trellis post) near a trunk: axis through `point` along
// `axis` (unit), radius in metres.
struct Pole {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  double radius_m = 0.0;
};

// What the merge stage knows about one tree.
struct TreeSeed {
  std::string id;
  Eigen::Vector3d trunk_point = Eigen::Vector3d::Zero();  // on the axis
  Eigen::Vector3d trunk_axis = Eigen::Vector3d::UnitZ();  // unit, up
  std::optional<double> trunk_radius_m;
  std::optional<Plane> ground;  // local ground; nullopt = unknown
  std::optional<Pole> pole;     // given pole; nullopt = detect
};

// Trunk base: the trunk axis meets `ground` (or the axis point itself when
// the axis is parallel to the plane).
Eigen::Vector3d TrunkBase(const TreeSeed& tree, const Plane& ground);

struct SegmentationOptions {
  double ground_band_m = 0.05;
  double end_half_length_m = 0.0;  // 0 = mirrored half-spacing
  double single_tree_half_length_m = 1.5;
  double cuboid_half_width_m = 0.0;  // 0 = d_s (see above)
  // Cutting planes at the density valley between trunks (see above).
  bool cut_at_density_valley = true;
  double cut_bin_m = 0.02;
  double cut_smoothing_m = 0.10;
  double cut_search_margin = 0.25;  // of the trunk-to-trunk span
  int cut_min_points = 200;
  // > 0: the cut is placed per height band of this size (see above); 0 =
  // one vertical plane per pair (the paper's).
  double cut_band_m = 0.2;
  int cut_band_min_points = 100;  // a band with fewer keeps the pair's cut
  // ... as does a band without a gap: its valley's smoothed density above
  // this share of the band's mean density over the search range.
  double cut_band_max_valley_depth = 0.1;
  bool use_half_cylinders = true;
  // Pole.
  bool remove_pole = true;
  bool detect_pole = true;  // when the seed gives no pole
  double pole_search_min_height_m = 0.1;
  double pole_search_max_height_m = 0.6;
  double pole_min_distance_m = 0.08;  // from the trunk axis (> trunk radius)
  // Default: anywhere in the tree's segment (an end tree's half-cylinder
  // reaches sqrt(2) d_s beyond its trunk, where a row's end post stands).
  double pole_max_distance_m = std::numeric_limits<double>::infinity();
  double pole_min_radius_m = 0.01;
  double pole_max_radius_m = 0.10;
  double pole_inlier_m = 0.01;
  int pole_min_inliers = 30;
  double pole_min_height_coverage = 0.6;
  double pole_margin_m = 0.03;
  // A circle with more points well inside it than this share of its inliers
  // is not a (hollow) pole.
  double pole_max_inside_fraction = 0.1;
  double pole_track_slice_m = 0.2;
  double pole_detect_slab_m = 0.2;
  int pole_ransac_iterations = 500;
  uint64_t seed = 1;
  // Components.
  // Wires.
  bool remove_wires = true;
  double wire_radius_m = 0.08;
  int wire_min_neighbors = 5;
  // More neighbours than this: not a wire (a wire of a cloud with 2 cm
  // point spacing has about 2 r / 2 cm = 8, a ribbon 30-50; a crown or a
  // trunk hundreds).
  int wire_max_neighbors = 80;
  double wire_min_linearity = 0.7;
  double wire_max_angle_deg = 15.0;
  // Each wire point's local line is followed this far (either way) into
  // the crowns, taking the points within wire_extend_tube_m of it.
  double wire_extend_m = 0.5;
  double wire_extend_tube_m = 0.015;
  // Wire curves through the crowns (0 = no bridging).
  double wire_bridge_max_gap_m = 2.0;
  double wire_min_length_m = 0.5;
  double wire_track_tolerance_m = 0.02;
  double wire_tube_sigmas = 3.0;
  double wire_tube_min_m = 0.015;
  double wire_tube_max_m = 0.04;
  bool remove_small_components = true;
  double component_voxel_m = 0.05;
  double min_component_fraction = 0.05;
  void Check() const;  // std::invalid_argument naming the field
};

// Per-point labels of the segmentation.
inline constexpr int kLabelUnassigned = -1;  // outside every tree region
inline constexpr int kLabelGround = -2;
inline constexpr int kLabelPole = -3;
inline constexpr int kLabelSmallComponent = -4;
inline constexpr int kLabelWire = -5;

struct TreeSegment {
  std::string id;
  std::vector<size_t> point_indices;  // into the cloud, ascending
  std::string status = "ok";          // "ok", "no_ground", "no_points"
  Eigen::Vector3d base = Eigen::Vector3d::Zero();    // trunk base
  Eigen::Vector3d along = Eigen::Vector3d::UnitX();  // track direction
  double half_length_before_m = 0;  // d_s towards the previous tree
  double half_length_after_m = 0;   // d_s towards the next tree
  std::optional<Pole> pole;         // removed pole (given or detected)
  bool pole_detected = false;
  size_t num_pole_points = 0;
  size_t num_small_component_points = 0;
  int num_components_removed = 0;
};

struct Segmentation {
  std::vector<TreeSegment> trees;  // in the input order
  std::vector<int> labels;         // per point: tree index or kLabel*
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();  // row up
  std::vector<size_t> track_order;  // tree indices along the track
  size_t num_ground_points = 0;
  size_t num_wire_points = 0;
  int num_wires = 0;  // wire curves bridged through the crowns
};

// Wire detection alone (exposed for tests): per point of `positions`, true
// when it is a wire point as defined above (`along`: the row's horizontal
// track direction, `up`: row up). `candidates` (optional, one per point)
// restricts both the points tested and their neighbours (SegmentTrees
// passes the points above the ground). `num_wires` (optional): the number of
// wire curves bridged.
std::vector<bool> DetectWirePoints(const std::vector<Eigen::Vector3d>& positions,
                                   const Eigen::Vector3d& along,
                                   const Eigen::Vector3d& up,
                                   const SegmentationOptions& options,
                                   const std::vector<bool>* candidates = nullptr,
                                   int* num_wires = nullptr);

// Requires at least one tree with a ground plane (std::invalid_argument
// otherwise, as for bad options). Trees without a ground get status
// "no_ground" and no points; their trunks still shape the track.
Segmentation SegmentTrees(const PointCloud& cloud,
                          const std::vector<TreeSeed>& trees,
                          const SegmentationOptions& options = {});

// Pole detection alone (exposed for tests): RANSAC of a vertical circle on
// `points` (already restricted to the search band and annulus).
std::optional<Pole> DetectVerticalPole(
    const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& up,
    const SegmentationOptions& options);

// Voxel connectivity (exposed for tests): component id per point, and the
// number of points per component.
std::vector<int> VoxelComponents(const std::vector<Eigen::Vector3d>& points,
                                 double voxel_m, std::vector<size_t>* sizes);

}  // namespace treemorph
