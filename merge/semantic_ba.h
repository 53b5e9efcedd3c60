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
// Object gauge (why the solve used to end on "more than 5 consecutive
// invalid steps"). No residual of Eq. (9) can fail to evaluate at a trial
// point: E_o and E_i project the model point with fixed intrinsics and
// compare it with the keypoint and with the depth point Xbar_p measured
// once, at the keypoint, before the solve (no depth map is looked up during
// the solve, so a point whose projection leaves the image at a trial point
// keeps a smooth, finite residual), and phi_0 / phi_1 are defined
// everywhere (semantic_ba_cost_functions.h). And a cost that cannot be
// evaluated at a trial point is not an invalid step in Ceres: the step is
// rejected (infinite cost) and the trust region shrinks. The invalid steps
// were the linear solver's: "CHOLMOD warning: Matrix not positive
// definite" (the log of the 4-tree `tiny` demo row shows 16 in its 50
// iterations, 243 in 500 with the grounds left out). Two things made the
// reduced camera system singular once Levenberg-Marquardt's damping had
// become small (trust region radius up to Ceres' 1e16):
//  * each object's pose had directions that no residual sees: a trunk
//    cylinder's turn about and slide along its own axis, a ground slab's
//    turn about its normal and slide in its plane. They are now left out of
//    the solve (NewObjectRotationManifold / NewObjectTranslationManifold),
//    which changes no cost and no minimum (SemanticBaGauge test);
//  * a ground slab whose points all lie inside it (phi_0 = 0, no Jacobian)
//    or with only one or two points outside has no or rank-deficient
//    information, and Ceres eliminates the objects like the 3D points
//    (Schur complement). The trust region is capped at
//    max_trust_region_radius = 1e8, so the damping never falls below 1e-8
//    of the Jacobian's column norms: still Gauss-Newton on every observed
//    direction, but the system stays factorizable (the `tiny` row: 5
//    invalid steps with the manifolds alone, none with the cap).
// The modelling gap behind the second point (an annotated ground patch
// that lies inside its slab carries no information about the slab's pose)
// is Eq. (9)'s own: phi_0 is zero inside the slab; it is left as printed.
//
// Stopping. The solves run to convergence; the iteration caps (500) are a
// safety net, and the report says which rule ended each solve
// (SemanticBaSolveReport: iterations, Ceres' termination type and message,
// initial and final cost, whether the cap was hit). What the later stages
// need from Eq. (9) is the camera poses (fuse_cloud carries each frame's
// depth map with its pose) and the objects, so the tolerances are chosen by
// how far those still are from the minimum when the solve stops, against
// reference solves to Ceres tolerances of 1e-15 (the synthetic merge
// benchmark's 8- and 30-tree rows, no / default / strong drift; every
// start reaches the same minimum, cost 815.6212 and 2992.2301):
//  * the Eq. (9) solve takes non-monotonic steps (`nonmonotonic_steps`):
//    its cost is a narrow curved valley (the row's soft bending, weakly
//    observed by depth and trunks) with kinks (phi_0 at the slab faces,
//    the Huber thresholds), where monotonic Levenberg-Marquardt rejected a
//    third of its steps and crept: stopped at the former 50-iteration cap
//    the cameras were 4.9-7.8 mm (8 trees) and 31-160 mm (30 trees) from
//    the minimum, and monotonic LM with tolerance 1e-15 took up to 2422
//    iterations; with non-monotonic steps the references take 17-213;
//  * function_tolerance 1e-8 (an iteration that changes the cost by less
//    than 1e-8 of it ends the solve) and, because non-monotonic steps can
//    wander above the lowest cost and back without ever taking such a
//    small step, the same tolerance on the lowest cost so far over the
//    last best_cost_window = 30 iterations (StopMonitor; without it the
//    benchmark's 30-tree row without drift, solved without the
//    pre-alignment, ran into the 500 cap): the cameras end within 0.06 mm
//    of the minimum (trunk axes 0.045 mm, ground planes 0.30 mm, which a
//    slab leaves free inside it) after 13-102 iterations; function
//    tolerances 1e-6 and 1e-7 leave up to 0.47 mm; a window of 10 stopped
//    the drift rows 4-27 mm short;
//  * pose_motion_tolerance_m 1e-5: the solve also ends when no camera and
//    no object moves by more than 10 um (its centre plus 1 m times its
//    rotation angle) in three successful iterations in a row, taken with
//    the trust region at its cap (StopMonitor; Ceres reports
//    USER_SUCCESS, the report converged). On the `tiny` demo row the
//    depth terms of the sparse points creep for hundreds of iterations
//    (Huber's linear part: each step a reweighted least-squares step)
//    while the cameras stay put: the cost rule alone took 330 iterations,
//    this one 32, with the cameras 0.054 mm from a 3000-iteration solve
//    (1e-6: 107 iterations, 0.035 mm; the former 50-iteration cap: 0.05
//    mm). On the synthetic rows it never fires before the cost rules.
// Converged, the 30-tree benchmark rows end at the same minimum whatever
// their drift: camera ATE 15.6 mm against the truth (the cap left 5.9-19.3
// mm, wherever the creep had got to), trunks 0.19-0.20 mm as before.
//
// Speed (measured on a shared 2-core machine, other jobs at load 2-4):
// on a synthetic row of real size (8 trees, 84 images, 49k points, 440k
// reprojection and 440k depth residuals) an Eq. (9) iteration costs 1.5 s
// on 1 thread: Jacobian evaluation 40 %, the linear solver (Schur
// elimination of the points and objects, CHOLMOD on the cameras) 35 %,
// residual evaluation 12 %, the per-term progress line 7 %; the
// pre-alignment solve costs about as much as the Eq. (9) solve, setup
// (problems built twice, RMS evaluations) 15 % of the stage. With long
// tracks (330 images, 25k points seen 36 times each, 880k + 880k
// residuals) the linear solver is 66 % (the Schur elimination grows with
// the square of the track length). SPARSE_SCHUR stays the default:
// DENSE_SCHUR gave the same answer in times within this machine's noise at
// 84 and 330 images (it grows as the cube of the images: the rows have
// 400-1200), ITERATIVE_SCHUR with SCHUR_JACOBI took 22 iterations and 8x
// the time for a different answer (camera ATE 0.46 against 0.41 mm). Two
// threads against one: 96 against 138 s for that Eq. (9) solve, same
// answer (the pipeline passes all cores).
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
  // preconditioner) or "dense_schur"; see "Speed" above.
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
