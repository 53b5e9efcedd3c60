#pragma once

// Trunk diameter from both sides jointly, Eq. (8) of the paper (Sec.
// "Measuring Tree Morphology", "Trunk Diameter"):
//
//   argmin_{F n_d, B n_d, F O_d, B O_d, r_d}
//       sum_{p in {F, B}} e_d^2(X_p, d) + lambda sum_c E_l(c, d),
//   E_l(c, d) = |c_d l_alpha - c l_a|^2 + |c_d l_beta - c l_b|^2.
//
// i.e. EACH SIDE keeps its own cylinder axis (n) and origin (O) -- the two
// sides' trunks may still be offset after the merge -- and the two
// cylinders share ONE radius r_d. The diameter is 2 r_d.
//
//  * X_p: the trunk points of side p (front F / back B) in the merged world
//    frame (volumetrically fused points of the frames near the annotated
//    ones, or the annotated depth points), restricted to the measurement
//    slice: the points whose height above the local ground, measured along
//    the side's axis from the trunk base (axis meets ground), is within
//    +-slice_half_height_m of measurement_height_m, and (gate) close to the
//    side's current cylinder, and (max_arc_deg) on the central part of the
//    side's visible arc. e_d is the point-to-cylinder distance
//    (trunk_cost_functions.h, CylinderPointDistanceCost).
//  * c: every annotated frame of either side, with its merged pose
//    cam_from_world; c l_a, c l_b its two observed trunk boundary lines and
//    c_d l_alpha, c_d l_beta the boundaries of ITS side's cylinder (radius
//    r_d) projected into c, all as unit interpretation-plane normals in the
//    camera frame (trunk_cost_functions.h, CylinderBoundaryPlanes).
//
// Weighting, as in the per-frame fit (semantic/trunk_fit.h, Eq. (4)): a point
// residual is e_d / sigma_d * sqrt(n_eff / N_p) (N_p slice points of side p,
// n_eff = depth_effective_samples per side: depth errors on a trunk are
// correlated), a line residual is its E_l term divided by sigma_l =
// edge_sigma_px / f; i.e. lambda = sigma_d^2 N_p / (n_eff sigma_l^2) in the
// paper's form. Both terms under a Huber loss (points at huber_sigmas
// sigma_d, lines at huber_edge_sigmas sigma_l).
//
// E_l comes in two forms (TwoSidedTrunkOptions::edge_residual): "normal",
// |l_hat - l_hat_obs| of the unit line vectors exactly as Eq. (8) writes
// it, and "ends" (default), the same normalised lines compared at the
// observed segment's two ends (the angles of the ends from the projected
// boundary plane). A trunk band's segments are short (10-40 px), so the
// tilt of a detected line is known to a few degrees only, and the
// "normal" difference, which weighs tilt like position, is then dominated
// by tilt noise (tens of sigma_l; measured on the synthetic rows, see the
// report of build_trees); "ends" weighs tilt by the segment's length.
//
// Procedure: each side alone first (the same problem with one side: the
// "one side only" diameters; depth terms only, then with the boundary lines
// that agree with that depth-only cylinder, see edge_gate_m, or, when none
// does, with the side's initial cylinder), then the
// joint problem started from them (shared radius = mean of the two) with
// the lines each side kept. Every solve runs `num_rounds`
// rounds; each round re-selects the slice and the gate from the current
// cylinder (first round: initial_gate_m from the side's initial cylinder,
// later: gate_sigmas sigma_d). Ceres, Levenberg-Marquardt, dense QR; the
// axes on SphereManifold<3>, each origin moving in the plane perpendicular
// to its initial axis (2 dof), the radius bounded to [min, max].
//
// A tree seen from one side only gets that side's value with status
// "one_side_only"; a side that cannot be fitted (not seen, too few slice
// points, Ceres failure, radius at a bound) says why in its own status and
// never stops the row.
//
// Frames and units: merged world frame, metres; cameras x right, y down,
// z forward.

#include <ceres/ceres.h>

#include <Eigen/Core>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/geometry.h"
#include "semantic/trunk_cost_functions.h"
#include "semantic/world_boundary_cost_functions.h"

namespace treemorph {

// One annotated frame c: its merged pose and observed boundary lines.
struct TrunkEdgeFrame {
  std::string image_name;
  Rigid3d cam_from_world;  // merged frame
  double focal_px = 0.0;   // for sigma_l = edge_sigma_px / focal_px
  // Observed boundary lines (c l_a, c l_b) as unit interpretation-plane
  // normals in the camera frame, the trunk on their positive side
  // (InterpretationPlaneNormal of semantic/trunk_fit.h); 0, 1 or 2.
  std::vector<Eigen::Vector3d> line_normals;
  // Optional, one per line: the bearings (camera frame, any length) of the
  // detected segment's two ends. With them the gate (edge_gate_m) uses the
  // lateral distance of the segment's centre from the projected boundary,
  // and edge_residual "ends" is available.
  std::vector<std::array<Eigen::Vector3d, 2>> line_ends;
};

struct TwoSidedTrunkSideInput {
  // The side's trunk points X_p (merged world frame); the slice is taken
  // here, so all trunk points may be given.
  std::vector<Eigen::Vector3d> points;
  std::vector<TrunkEdgeFrame> frames;  // the side's annotated frames
  // The side's trunk cylinder (start; axis pointing up); nullopt = the side
  // does not see the tree.
  std::optional<Cylinder> initial;
};

struct TwoSidedTrunkInput {
  TwoSidedTrunkSideInput front, back;
  Plane ground;                       // local ground (merged frame), normal up
  double measurement_height_m = 0.3;  // above the ground, along the axis
};

struct TwoSidedTrunkOptions {
  double slice_half_height_m = 0.05;
  // Depth noise of the trunk points (fused or raw) and its Huber threshold.
  double point_sigma_m = 0.003;
  double huber_sigmas = 2.0;
  // Effective number of independent measurements per side (trunk_fit.h).
  double depth_effective_samples = 4.0;
  bool use_edges = true;  // the lambda sum_c E_l terms
  double edge_sigma_px = 1.0;
  // Form of E_l: "normal" = |l_hat - l_hat_obs| of the unit interpretation
  // plane normals, as Eq. (8) writes it; "ends" = the angles of the
  // observed segment's two ends from the projected boundary plane (the same
  // normalised lines compared at the segment's ends; falls back to
  // "normal" for a line given without ends). For the short segments of a
  // trunk band (10-20 px) the normal difference is dominated by the
  // segment's poorly determined tilt (a few degrees, i.e. tens of sigma_l),
  // which "ends" weighs correctly; "ends" is the default.
  std::string edge_residual = "ends";
  double huber_edge_sigmas = 3.0;
  // A boundary line farther than this (metres at the trunk's distance, i.e.
  // an angle of edge_gate_m / distance) from the nearer boundary of the
  // side's depth-only cylinder is a failed detection (background or shadow
  // edge) and is left out; so are two lines of one frame that match the
  // same boundary.
  double edge_gate_m = 0.015;
  // Only the central arc of each side's points enters the point term: the
  // points within this angle about the axis of the side's view direction
  // (the mean radial direction of its slice points). Near the silhouette
  // the depth is unreliable (grazing incidence; flying pixels between
  // trunk and background, which a TSDF fuses into a skirt that widens the
  // trunk); the boundary lines carry the silhouette instead. 90 = all.
  double max_arc_deg = 60.0;
  // Points further than this from the initial cylinder's surface are left
  // out of the first round; later rounds gate at gate_sigmas sigma_d.
  double initial_gate_m = 0.05;
  double gate_sigmas = 5.0;
  int num_rounds = 3;
  double min_radius_m = 0.005;
  double max_radius_m = 0.30;
  int min_points = 30;  // slice points per side
  int max_num_iterations = 100;
  void Check() const;  // std::invalid_argument naming the field
};

struct TwoSidedTrunkSideResult {
  // "ok", "not_seen", "too_few_points", "refine_failed",
  // "radius_out_of_range".
  std::string status = "not_seen";
  // One side only: Eq. (8) with this side's terms alone.
  std::optional<double> diameter_m;
  Cylinder single_cylinder;  // point on the axis at the measurement height
  // The side's cylinder in the joint fit (radius = the shared r_d).
  Cylinder joint_cylinder;
  int num_slice_points = 0;   // in the last round of the single fit
  int num_edge_terms = 0;     // lines used
  int num_edge_rejected = 0;  // lines failing the gate
  // No line agreed with the depth-only fit, more agreed with the side's
  // initial cylinder: the lines were gated against that, which then
  // started the fit with lines.
  bool edges_gated_by_initial = false;
  double rms_m = 0.0;         // slice points, single fit
  double rms_edge_px = -1.0;  // line misfit (single fit), pixels
};

struct TwoSidedTrunkResult {
  // "ok" (both sides), "one_side_only", "no_side" (neither side fitted),
  // "joint_failed" (both sides fitted alone, the joint solve failed: the
  // mean of the two is reported).
  std::string status = "no_side";
  std::optional<double> diameter_m;  // 2 r_d (or the one side's value)
  double radius_m = 0.0;
  // The tree's trunk: unit axis = normalised sum of the fitted sides' axes
  // (up), point = mean of their axis points at the measurement height,
  // radius = r_d.
  Cylinder trunk;
  // Distance between the two sides' joint axes at the measurement height.
  std::optional<double> axis_offset_m;
  TwoSidedTrunkSideResult front, back;
  double final_cost = 0.0;
  int num_iterations = 0;
};

// Throws std::invalid_argument for bad options or input (non-unit ground
// normal, negative measurement height); never for a failed fit.
TwoSidedTrunkResult FitTwoSidedTrunk(const TwoSidedTrunkInput& input,
                                     const TwoSidedTrunkOptions& options = {});

// Height of x above `ground` along `axis` measured from the trunk base
// (the line point + s axis meets the plane): axis . (x - base).
double HeightAlongAxis(const Cylinder& trunk, const Plane& ground,
                       const Eigen::Vector3d& x);
// The point of the cylinder's axis at height h above `ground` along it.
Eigen::Vector3d AxisPointAtHeight(const Cylinder& trunk, const Plane& ground,
                                  double h);

}  // namespace treemorph
