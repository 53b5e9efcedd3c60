#pragma once

// Trellis poles of one side (beyond the paper).
//
// Why: the initial transformation (Eqs. (5)-(7)) takes the two sides'
// relative tilt from the trunk axes and the local ground normals. Both are
// biased per side on the annotated 6-10 cm trunk bands (errors in variables
// along the depth rays, the trunk's taper, one half-shell seen) and a
// ground patch seen from one side is not the same surface as the patch
// seen from the other (bench/RESULTS.md, sessions 9-10: 7-28 mrad per side,
// a relative roll of 9 mrad on `default-s2` that puts the two halves of a
// crown 1-2 cm apart). The trunk's taper and a relative roll are
// indistinguishable in the two half-shells of one trunk. A trellis post is
// a straight, untapered object 2-4 m tall that both sides see over most of
// its length: its axis is fixed to about a milliradian by either side
// alone, so the two sides' axes of one post give the relative tilt.
//
// DetectTrellisPoles, on a side's depth points in its world frame:
//  1. Row frame: "up" (the side's mean trunk axis), the row direction (the
//     principal direction of the trunk points across up) and the row line
//     through the trunks' centroid; the search covers a corridor of
//     +-corridor_half_width_m about the line, from beyond_ends_m before the
//     first trunk to beyond_ends_m past the last, heights [min_height_m,
//     max_height_m] along up from the trunks' centroid.
//  2. Candidates: a grid of cell_m cells across up, height slabs of slab_m.
//     A slab of a cell is "post-like" when the square of half-width
//     max_radius_m around the cell holds at least min_slab_points points and
//     the ring up to ring_m beyond it holds no more points than the square
//     (a thin vertical object with free space around it; foliage fills
//     both). A cell's score is its number of post-like slabs; cells with at
//     least min_length_m / slab_m / 2 of them, farther than
//     trunk_clearance_m from every trunk, are tried best first.
//  3. Fit: the points within max_radius_m + ring_m of the candidate; start
//     from an algebraic circle fit of its post-like slabs' points across up;
//     RefineCylinder (cylinder_ransac.h: axis, position, radius in
//     [min_radius_m, max_radius_m], the orthogonal distances with a Huber
//     loss at half the gate), three rounds, each keeping
//     the points within a gate of 3 robust sigmas of the surface (at least
//     min_inlier_m, at most max_inlier_m).
//  4. Accepted when the radius is inside its bounds (not at one), the axis
//     within max_tilt_deg of up, the inliers span at least min_length_m
//     along it with at least min_coverage of that span's slabs holding
//     inliers, and no accepted pole is within min_separation_m.
// Poles are numbered P-01, ... in order along the row direction.

#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "semantic/semantic_objects.h"

namespace treemorph {

struct PoleDetectionOptions {
  double min_radius_m = 0.025;
  double max_radius_m = 0.08;
  double corridor_half_width_m = 0.4;
  double beyond_ends_m = 1.5;
  double min_height_m = -0.5;
  double max_height_m = 4.0;
  double trunk_clearance_m = 0.2;
  double cell_m = 0.04;
  double slab_m = 0.1;
  double ring_m = 0.12;
  int min_slab_points = 4;
  double min_length_m = 1.5;
  double min_coverage = 0.5;
  double min_inlier_m = 0.01;
  double max_inlier_m = 0.04;
  double max_tilt_deg = 10.0;
  double min_separation_m = 0.5;
  int max_candidates = 50;
  int min_inliers = 200;
  // Throws std::invalid_argument naming the bad field.
  void Check() const;
};

struct PoleDetectionReport {
  int num_points = 0;       // in the corridor
  int num_candidates = 0;   // tried
  std::map<std::string, int> rejected;  // by reason
  std::string message;      // why nothing was searched (empty otherwise)
};

// `trunk_points`: a point on each trunk axis of the side (at least two, else
// nothing is searched and report->message says why); `up`: the side's up.
std::vector<PoleObject> DetectTrellisPoles(
    const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& up,
    const std::vector<Eigen::Vector3d>& trunk_points,
    const PoleDetectionOptions& options, PoleDetectionReport* report = nullptr);

}  // namespace treemorph
