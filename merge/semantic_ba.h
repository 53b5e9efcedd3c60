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
// scale is fixed by the metric depth terms; each object's own gauge is left
// out (see "Object gauge"). Solved with Levenberg-Marquardt, to convergence
// (see "Stopping").
//
// Additions to the printed method (each an option; the reasons and the
// measurements behind them are in bench/semantic_ba_notes.md):
//  * Object gauge: each object's unobservable directions (a cylinder's
//    turn about and slide along its axis, a slab's turn about its normal
//    and slide in its plane) are left out of the solve
//    (NewObjectRotationManifold / NewObjectTranslationManifold), and the
//    trust region is capped (max_trust_region_radius) so the reduced
//    camera system stays factorizable. Neither changes a cost or a minimum.
//  * Stopping: solves run to convergence (function_tolerance, the same
//    tolerance on the best cost over best_cost_window iterations, and
//    pose_motion_tolerance_m), with non-monotonic steps; the iteration cap
//    is a safety net and SemanticBaSolveReport says which rule ended each
//    solve.
//  * Pre-alignment (`prealignment`): Eq. (9) is first solved with each
//    trunk's phi_1 replaced by an axis term (SemanticAxisCost: each frame's
//    trunk points summarised by the ends of the axis segment they span),
//    which has no inverted-shell minimum; its solution starts Eq. (9),
//    which is then solved as printed and whose result alone is returned.
//  * Ground heights (`ground_height_weight`, 0 = off): one residual per
//    frame and ground object, the mean signed distance of its ground
//    points from the slab's mid-plane.
//  * Relative tilt and height (`keep_initial_tilt`, on): when the slabs
//    leave at least tilt_free_play_m of free play, the horizontal-axis
//    rotation and the vertical shift of the back side's mean motion
//    relative to the front (which Eq. (9) cannot observe from short trunk
//    bands) are undone after the solve and the objects refitted; the
//    report gives what was undone (tilt_reset_rad, height_reset_m).
//  * Correlated points of a frame (`frame_point_correlation`): each
//    point's term weighted by 1 / (1 + (m - 1) rho) for a frame of m
//    points; rho is estimated on every run (report.frame_correlation) by a
//    one-way random-effects ANOVA of the phi_1 residuals; 0 = independent
//    points (Eq. (9) as printed), negative = use the estimate.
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
  // See "Relative tilt and height" above; false: Eq. (9)'s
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
  // Every solve runs to convergence (see "Stopping" above): the iteration
  // caps are a safety net only, and a solve that reaches one says so
  // (SemanticBaSolveReport::cap_reached). 0: no iterations (the initial
  // transformation alone).
  int max_num_iterations = 500;  // of the Eq. (9) solve
  // Pre-alignment stage (see above); 0 iterations or false: Eq. (9) only.
  bool prealignment = true;
  int prealignment_max_num_iterations = 500;
  double prealignment_huber_m = 0.01;  // Huber threshold on the axis offset
  // The pre-alignment only has to bring each trunk into phi_1's basin (well
  // within a radius), so it stops at a coarser relative cost change; its
  // slow tail (the row's soft bending mode) is left to the Eq. (9) solve.
  double prealignment_function_tolerance = 1e-5;
  double function_tolerance = 1e-8;
  double gradient_tolerance = 1e-10;
  double parameter_tolerance = 1e-9;
  // See "Stopping" above: non-monotonic steps in the Eq. (9) solve, and
  // Levenberg-Marquardt's trust region (the inverse of its damping, relative
  // to the Jacobian's column norms) at most this large.
  bool nonmonotonic_steps = true;
  double max_trust_region_radius = 1e8;
  // The Eq. (9) solve also ends when no camera and no object moves by more
  // than pose_motion_tolerance_m (its origin, plus 1 m times its rotation
  // angle) in pose_motion_window successful iterations in a row; 0: Ceres'
  // tolerances only.
  double pose_motion_tolerance_m = 1e-5;
  int pose_motion_window = 3;
  // With non-monotonic steps the Eq. (9) solve also ends when the lowest
  // cost so far has dropped by at most function_tolerance of it in the last
  // best_cost_window iterations (0: off).
  int best_cost_window = 30;
  // See "Object gauge" above; false: the object poses move in all six
  // directions, as before (for comparison only: the solve then ends on
  // consecutive invalid steps once the damping is small).
  bool fix_object_gauge = true;
  // Ceres linear solver of the solves: "sparse_schur" (SuiteSparse, or Eigen
  // when Ceres has no SuiteSparse), "iterative_schur" (SCHUR_JACOBI
  // preconditioner) or "dense_schur"; see "Speed" in bench/semantic_ba_notes.md.
  std::string linear_solver = "sparse_schur";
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

// One Ceres solve (the pre-alignment, Eq. (9), the tilt reset's object fit).
struct SemanticBaSolveReport {
  int num_iterations = 0;      // Ceres iterations (invalid steps included)
  int max_num_iterations = 0;  // the cap it ran with
  bool cap_reached = false;    // stopped by the cap, not by a tolerance
  bool converged = false;      // termination_type == "CONVERGENCE"
  // Ceres' TerminationType ("CONVERGENCE", "NO_CONVERGENCE", "FAILURE",
  // ...; "NOT_RUN" when there was nothing to solve) and its message (which
  // tolerance was reached, or why it stopped).
  std::string termination_type = "NOT_RUN";
  std::string message;
  double initial_cost = 0, final_cost = 0;  // Ceres' 0.5 * sum rho(r^2)
  // Steps the linear solver could not compute (invalid) or that did not
  // lower the cost enough (unsuccessful).
  int num_invalid_steps = 0, num_unsuccessful_steps = 0;
  std::string linear_solver;  // as Ceres used it
  // The largest pose motion of the last successful iteration (metres, see
  // pose_motion_tolerance_m); 0 when not monitored.
  double last_pose_motion_m = 0;
  double time_s = 0;
  std::vector<double> costs;  // after each iteration (0 = initial)
  std::string ToString() const;  // one line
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
  // The Eq. (9) solve (num_iterations, converged and termination repeat
  // its num_iterations, converged and message), the pre-alignment and the
  // tilt reset's object fit.
  SemanticBaSolveReport solve, prealignment_solve, tilt_reset_fit_solve;
  int num_iterations = 0;
  bool converged = false;
  std::string termination;
  double time_s = 0;
  std::string ToString() const;
  // One line: iterations, cap, termination and cost of the pre-alignment
  // and Eq. (9) solves.
  std::string SolveLine() const;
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
