#pragma once

// Semantic bundle adjustment of the two sides, Eq. (9) of the paper (Sec.
// "Semantic Bundle Adjustment"), in the front side's metric world frame.
//
// One Ceres problem holds
//  * every camera pose (qvec w,x,y,z on QuaternionManifold + tvec,
//    cam_from_world) and every 3D point of the front model and of the back
//    model, the back first carried into the front frame by the initial
//    transformation front_from_back;
//  * the single-side terms J of Eq. (2) for both sides: E_o
//    (ReprojectionCost, colour pixels, Huber huber_reprojection_px) for every
//    2D point with a 3D point, and E_i (DepthIrCost, IR pixels, or the
//    DepthPointCost fallback when the rig has neither an IR camera nor a
//    stereo baseline; Huber huber_depth_px, weight depth_weight) for every
//    depth observation;
//  * one object per tree seen from both sides (trunk: cylinder, ground:
//    plane slab) with ONE pose object_from_world = [R_s|t_s] (angle-axis +
//    translation): the cylinder axis is the object x axis with the fixed
//    radius r_s (mean of the two sides' fitted radii), the plane normal is
//    the object z axis with the fixed half-thickness t_s (mean of the two
//    sides' t_s). For every annotated depth point Xbar_p of every frame that
//    sees the object (at most max_points_per_observation per frame, evenly
//    subsampled) the residual sqrt(lambda_s) * phi_l(T_s T_c^-1 Xbar_p)
//    (semantic_ba_cost_functions.h) under a Huber loss whose threshold is
//    huber_semantic_m of phi. Initial pose: the mean of the front fit and
//    the transformed back fit (axes sign-aligned, points averaged after
//    projecting the back point onto the front axis / plane normal line).
// Gauge: the pose of the first front image (name order) is held constant;
// scale is fixed by the metric depth terms. Solved with Levenberg-Marquardt.
//
// Optimisation strategy (not a change of the objective): pre-alignment.
// phi_1 has a small basin of convergence: when the two sides' halves of a
// trunk are more than about a diameter apart after the rigid initial
// transformation (drift at the ends of a long row), the object cylinder
// starts between them and each half-shell settles on the FAR side of the
// cylinder, curvature inverted -- a local minimum of Eq. (9) with phi of
// ~1 cm and the trunks still ~2 radii apart, whatever the Huber scale or
// lambda_s (measured on a 30-tree drift row: the 4 trees at each end stay
// at 80-110 mm while the middle ones reach < 1 mm; a least-squares run,
// huber_semantic_m = 1 m, stalls identically). So, when `prealignment` is
// on, the same problem is first solved with every trunk's phi_1 terms
// replaced by an axis term that has no such minimum: each frame's annotated
// trunk points are summarised by the segment of the side's fitted trunk
// axis they span (its two ends, computed once at the initial poses, in the
// frame's camera coordinates, each standing for half of the frame's points)
// and the residual is sqrt(lambda_s * m / 2) times the perpendicular offset
// of that end from the object's axis (SemanticAxisCost), under Huber at
// prealignment_huber_m; J and the grounds' phi_0 terms are as in Eq. (9).
// This is Eq. (6)'s "both trunk halves on one axis line" per frame with the
// camera poses free. Its solution (cameras, points, object poses) is the
// start of Eq. (9), which is then solved exactly as printed above (paper's
// lambda_s and Huber scales); only that second solve's result is returned.
//
// Ground heights (an addition to Eq. (9), `ground_height_weight`): phi_0
// is zero anywhere inside the slab of half-thickness t_s (5 cm, the local
// ground fit's boundary threshold), and nothing else in Eq. (9) fixes the
// two sides' relative height: the cylinder terms do not constrain a trunk
// along its axis and the sides share no features. Measured on the synthetic
// rows, the sides slid 3.4-6.0 cm apart along the ground normals inside the
// slabs (mean over the trees of a row; 0.2-0.7 cm after the initial
// transformation), and every tree's height came out 1.4-4.3 cm high on
// the default row, seed 2. A thinner slab ties them but also forces the
// two sides' differently tilted ground patches coplanar (3-5 degrees of
// relative tilt between the sides' trunks, +13-18 % hull volume). So each
// frame that sees a ground object adds one residual: the mean signed
// distance of its annotated ground points (as subsampled for phi_0) from
// the object's mid-plane, weighted by ground_height_weight * lambda_s *
// (its number of points), under the same Huber loss. Both sides' patches
// then straddle one mid-plane (their heights agree) while the slab leaves
// the plane's tilt to the patches. 0 (the default) = Eq. (9) as printed.
// Why it is off by default, measured on the default row, seed 2 (weight 1
// against 0): the sides' ground offsets 0.1-2.1 cm (was 3.5-6.0), tree
// height 0.8 cm mean abs error (was 2.5), but the angle between the two
// sides' trunk axes grew to 2.4-4.0 degrees (was 0.4-1.8), so the crowns'
// two halves no longer coincide: hull volume 9.8 % mean abs error (was
// 4.5 %), one tree's pole seen twice and its top kept. Something still
// couples the sides' height to their tilt; until that is found it is an
// option for height-first studies.
//
// The sides' relative tilt and height (`keep_initial_tilt`, on by
// default; an addition to Eq. (9)). With annotated trunk bands 6-10 cm
// tall (where the diameter is measured) and ground slabs of half-thickness
// 5 cm, Eq. (9) all but cannot observe three of the back side's rigid
// motions relative to the front: the rotations about horizontal axes (roll
// about the row, pitch along it) and the shift along the vertical. Measured
// at the true poses of the rendered default rows: turning the back side's
// trunk points about the row line by up to +-50 mrad changes the trunk
// cost by 0.3 %, with its minimum at -38 and -4.6 mrad (seeds 1 and 2), or
// at +15 and +42 mrad with phi_1 measured along the viewing ray instead:
// set by the depth noise on a short band, not by the trunks. (A depth
// camera's error lies along its rays, so on a band seen from above a point
// measured too near is also too high, and the orthogonal distance of phi_1
// tilts each side's half of a trunk towards its own camera.) The ground
// slabs are flat inside. Solved as printed, Eq. (9) turned the back side
// by 17-29 mrad and lifted it by 3-5 cm against the truth on all five
// benchmark rows (the initial transformation: 5-17 mrad, under 1 cm), which
// moves a crown 1.5 m up by 2.5-4.5 cm across the row and made the convex
// hulls 3.4 % too large. So after the solve, the horizontal-axis part of the
// back side's mean rigid motion relative to the front's (swing-twist about
// the mean trunk axis) is undone about the trunk objects' centre, and then
// its shift along that axis (unless ground_height_weight > 0, whose terms
// observe it); the objects are refitted with the cameras held. The
// rotation about the vertical, the horizontal shifts and every per-frame
// correction (drift) of the solve are kept, and the tilt and height are
// those of the initial transformation (Eqs. (6)-(7) over all trees).
// report.tilt_reset_rad / height_reset_m give what was undone. This is
// done only when the slabs do leave the sides free: when t_s less the
// ground points' own spread from the object's mid-plane at the initial
// poses (median over the grounds, report.slab_free_play_m) is at least
// tilt_free_play_m (1 cm). On the rendered rows t_s = 5 cm and the ground
// points lie within 2-2.5 cm of the plane; the synthetic merge benchmark's
// 3 mm slabs with 1 mm noise leave none, and there the grounds do hold the
// tilt (a reset there undid real corrections: 30-tree rows with strong
// drift, trunks 0.2 -> 2.6 mm).
//
// Correlated points of a frame (`frame_point_correlation`; a weighting of
// Eq. (9)'s sum over p, not a new term). Eq. (9) sums lambda_s phi^2 over
// every annotated point as if each were an independent measurement, so a
// frame with m points pulls its pose m times as hard as one point. But the
// points of one frame share errors: they come from one refined depth map
// (TSDF-fused, so its noise is smooth over the image) and one pose, and
// the band's depth error on a short band tilts and shifts all of it
// together (see below). With the frame's error split into a part common to
// its points (variance sigma_b^2) and a part of its own per point
// (sigma_w^2), the information of a frame's m points is that of
// m / (1 + (m - 1) rho) independent ones, rho = sigma_b^2 / (sigma_b^2 +
// sigma_w^2), and each point's term is weighted by 1 / (1 + (m - 1) rho)
// (a ScaledLoss on its Huber loss, so that the Huber threshold stays
// huber_semantic_m of phi). rho is estimated on every run from the signed
// phi_1 residuals of each frame's trunk points against its own side's
// fitted cylinder at the initial poses (one-way random-effects ANOVA over
// the frames, each (trunk, side) centred on its own mean, residuals
// winsorised at huber_semantic_m): report.frame_correlation. Independent
// point noise gives rho ~ 0 and Eq. (9) as printed. Off by default (the
// estimate is still computed and reported), for what it measured: on the
// rendered default row, seed 2 (the semantic points of refine_depth's
// maps), rho = 0.001 (sigma within a frame 4.2 mm, between frames 0.14
// mm): the per-pixel stereo noise dominates and the weighting changes
// nothing there; with 4 mm of common error per frame and tree against 1 mm
// per point (SemanticBa.CorrelatedFramePointsWeighAsFewerPoints) rho is
// estimated at 0.81-0.82 and the cameras end at 3.0-3.4 mm ATE instead of
// 5.3-6.8 mm. The estimate cannot tell a frame's pose error from its depth
// error: on the synthetic merge benchmark's injected drift (a random walk
// per frame) it reads rho = 0.17-0.18, and the solve then converges more
// slowly (30 trees, strong drift: 104 iterations to camera ATE 8.3 mm
// against 121 to 8.6 mm with rho = 0, but 18.5 against 5.9 mm at the
// benchmark's 50). On the rendered default row, seed 1, rho = 0.016
// changed nothing measurable (hull, height, trunks, cameras). So it is an
// option for depth maps with correlated error (a real sensor's smoothed
// depth), to be switched on when report.frame_correlation is large. The
// ground points and
// the ground-height terms get the same per-frame weight (their phi_0 is
// zero inside the slab, so rho is not estimated on them). The pre-
// alignment's axis terms keep their weight (they only bring the trunks
// into phi_1's basin).
//
// Units: lambda_s is in 1/m^2 so that sqrt(lambda_s) * phi is comparable to
// the pixel residuals of J; the default 1/(5 mm)^2 weighs 5 mm of semantic
// misfit like 1 px of reprojection error.

#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "colmap_ext/depth_ba.h"
#include "colmap_ext/reconstruction.h"
#include "colmap_ext/rig.h"
#include "merge/alignment_metrics.h"
#include "semantic/semantic_objects.h"

namespace treemorph {

struct SemanticBundleAdjustmentOptions {
  double lambda_s = 1.0 / (0.005 * 0.005);  // 1/m^2, Eq. (9)
  double huber_reprojection_px = 1.0;
  double huber_depth_px = 1.0;
  double huber_semantic_m = 0.01;  // Huber threshold on phi (metres)
  double depth_weight = 1.0;
  // E_i's association gate, as in Eq. (2) (DepthBundleAdjustmentOptions:
  // the same defaults); depth_gate_sigmas 0 disables it.
  double depth_gate_sigmas = 3.0;
  double depth_gate_min_m = 0.10;
  double sigma_disparity_px = 0.1;
  bool use_depth = true;      // E_i terms of Eq. (2)
  bool use_semantics = true;  // false: Eq. (2) on both sides only
  bool use_trunks = true;
  bool use_grounds = true;
  // See "The sides' relative tilt and height" above; false: Eq. (9)'s
  // solution as is.
  bool keep_initial_tilt = true;
  // ... when the ground slabs leave at least this much free play (t_s less
  // the spread of the ground points, median over the grounds); with
  // thinner slabs the grounds observe the tilt and height and the solve
  // keeps them.
  double tilt_free_play_m = 0.01;
  // See "Correlated points of a frame" above: the intra-frame correlation
  // of the annotated points' errors; 0 (the default): every point
  // independent, Eq. (9) as printed; negative: the estimate (always
  // computed and reported); at most 1.
  double frame_point_correlation = 0.0;
  double ground_height_weight = 0.0;  // see "Ground heights" above
  int max_points_per_observation = 50;
  int max_num_iterations = 50;  // of the Eq. (9) solve
  // Pre-alignment stage (see above); 0 iterations or false: Eq. (9) only.
  bool prealignment = true;
  int prealignment_max_num_iterations = 50;
  double prealignment_huber_m = 0.01;  // Huber threshold on the axis offset
  // The pre-alignment only has to bring each trunk into phi_1's basin (well
  // within a radius), so it stops at a coarser relative cost change; its
  // slow tail (the row's soft bending mode) is left to the Eq. (9) solve.
  double prealignment_function_tolerance = 1e-5;
  double function_tolerance = 1e-8;
  double gradient_tolerance = 1e-10;
  double parameter_tolerance = 1e-9;
  int num_threads = 2;
  bool print_progress = true;  // one line per iteration (cost per term)
  double default_measurement_height_m = 0.3;
  void Check() const;  // std::invalid_argument naming the field
};

struct SemanticBundleAdjustmentInput {
  Reconstruction front, back;  // each in its own metric world frame
  SideSemantics front_semantics, back_semantics;  // each in its own frame
  std::vector<DepthObservation> front_depth, back_depth;  // may be empty
  Rigid3d front_from_back;  // the initial transformation
  // Correspondences to leave out ("trunk:T-03", "ground:T-03"), e.g. the
  // rejected ones of the initial transformation.
  std::vector<std::string> excluded;
};

struct SemanticObjectResult {
  std::string tree_id;
  std::string kind;  // "trunk" / "ground"
  Rigid3d object_from_world_initial, object_from_world;
  double radius_or_t_s = 0;
  size_t num_front_points = 0, num_back_points = 0;
  double rms_phi_initial_m = 0, rms_phi_m = 0;  // over its points
  // The object in the merged world frame (axis = object x / normal = z).
  Cylinder cylinder;
  Plane plane;
};

struct SemanticBundleAdjustmentReport {
  size_t num_images = 0, num_points = 0;
  size_t num_reprojection_residuals = 0, num_depth_residuals = 0;
  size_t num_depth_gated = 0;  // left out of E_i by the association gate
  size_t num_semantic_residuals = 0, num_objects = 0;
  size_t num_missing_observation_images = 0;  // skipped observations
  std::string depth_residual_kind;
  double rms_reprojection_px_initial = 0, rms_reprojection_px = 0;
  double rms_depth_px_initial = 0, rms_depth_px = 0;
  double rms_semantic_m_initial = 0, rms_semantic_m = 0;  // phi
  std::vector<double> iteration_costs;  // Ceres cost after each iteration
  // Pre-alignment stage (empty / 0 when not run).
  size_t num_axis_residuals = 0;
  std::vector<double> prealignment_iteration_costs;
  int prealignment_num_iterations = 0;
  std::string prealignment_termination;
  // The ground slabs' free play at the initial poses (-inf: no ground).
  double slab_free_play_m = -std::numeric_limits<double>::infinity();
  // The intra-frame correlation used, its estimate and the estimate's
  // variance components (per point within a frame, per frame).
  double frame_correlation = 0, frame_correlation_estimated = 0;
  double frame_sigma_within_m = 0, frame_sigma_between_m = 0;
  double tilt_reset_rad = 0;  // keep_initial_tilt: the rotation undone
  double height_reset_m = 0;  // and the shift along the vertical undone
  int num_iterations = 0;
  bool converged = false;
  std::string termination;
  double time_s = 0;
  std::string ToString() const;
};

struct SemanticBundleAdjustmentResult {
  // Both sides in the front world frame after semantic BA.
  Reconstruction front, back;
  // Both sides' objects moved with their frames (MoveSemanticsWithCameras),
  // in the front world frame, before (after the initial transformation
  // only) and after semantic BA.
  SideSemantics front_semantics_initial, back_semantics_initial;
  SideSemantics front_semantics, back_semantics;
  std::vector<SemanticObjectResult> objects;
  std::vector<TrunkAlignment> alignment_initial, alignment_final;
  SemanticBundleAdjustmentReport report;
};

// The signed trunk residuals phi of one frame's (subsampled) annotated
// points against its own side's fitted cylinder, for the frame correlation.
struct FrameResiduals {
  size_t cell;  // one per (object, side)
  std::vector<double> r;
};

// The intra-frame correlation rho of the frames' residuals: a one-way
// random-effects model r = b_frame + e_point (variance components
// sigma_b^2, sigma_w^2; ANOVA estimator for unequal frame sizes, each
// (object, side) centred on its own mean; residuals winsorised at +-clip,
// the Huber threshold). rho = sigma_b^2 / (sigma_b^2 + sigma_w^2); 0 when
// there are fewer than two frames of two points.
struct FrameCorrelation {
  double rho = 0, sigma_within_m = 0, sigma_between_m = 0;
  size_t num_frames = 0;
};

FrameCorrelation EstimateFrameCorrelation(
    const std::vector<FrameResiduals>& frames, double clip);

// Throws std::invalid_argument for bad options. Observations whose image is
// not in the side's model are skipped and counted
// (report.num_missing_observation_images).
SemanticBundleAdjustmentResult SemanticBundleAdjust(
    const Rig& rig, const SemanticBundleAdjustmentInput& input,
    const SemanticBundleAdjustmentOptions& options = {});

// alignment.json: per tree the front/back trunk axis distance at the
// measurement height after the initial transformation and after semantic
// BA, summary, per-iteration cost and the report numbers.
std::string AlignmentToJson(const SemanticBundleAdjustmentResult& result);

}  // namespace treemorph
