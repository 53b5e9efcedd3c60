#pragma once

// Initial transformation between the two sides of a row (Sec. "Merging
// Two-Sides 3D Reconstruction", "Initial Transformation", Eqs. (5)-(7)).
//
// Frames: F = the front side's metric world frame, B = the back side's.
// The result front_from_back maps a point of B into F: x_F = R x_B + t.
//
// Correspondences are by tree id: every tree with a trunk cylinder on both
// sides (status "ok") gives a trunk pair (axis n_d, origin O_d); every tree
// with a local ground on both sides gives a ground pair (normal n_p, origin
// O_p). Constraints (primes = front, no prime = back):
//   Eq. (5)  R n_d = n'_d,  R n_p = n'_p                      (e1, e2)
//   Eq. (6)  n'_d x (R O_d + t - O'_d) = 0                     (e3, metres)
//   Eq. (7)  n'_p . (R O_p + t - O'_p) = 0                     (e4, metres)
//
// Pipeline (EstimateInitialTransform):
//  1. Orientation of the axes. The sign of a fitted axis or normal is not
//     meaningful and an SfM world frame has no known "up", so each side is
//     oriented by physics, not by +z: a ground normal is flipped so that the
//     trunk of the same tree (its cylinder point, which lies above the
//     ground) is on its positive side; the side's "up" is the consensus
//     (sign-aligned sum) of those normals, and every trunk axis and every
//     normal without a trunk is flipped to agree with it. When no tree of a
//     side has both a trunk and a ground, Options::{front,back}_up_hint is
//     used (e.g. the mean -y axis of the side's cameras), else the normals
//     are taken as stored ("normal up" in semantic_objects.h).
//  2. Robust consensus (beyond the paper): hypotheses from minimal sets of
//     two trunks and one ground (the ground of one of the two trees), each
//     solved in closed form (below); every correspondence is scored by its
//     residuals; the largest consensus wins. A wrong correspondence (e.g. a
//     tree id swapped on one side) shows as a large residual and is reported
//     in `rejected`, never silently absorbed.
//  3. On the consensus set: the linear system A x = b built exactly as the
//     paper prints it (BuildLinearSystem; x = [r1; r2; r3; t], r_i the
//     columns of R), solved by least squares; R projected onto the nearest
//     rotation in the Frobenius norm (SVD, det +1); t re-solved by least
//     squares given R. For numerical conditioning the system is built on
//     origins relative to each side's centroid (same matrix form; the
//     translation is mapped back exactly).
//     When A is rank-deficient (typical for a row: near-parallel trunks on a
//     line make the 9 entries of R under-determined as a linear map), the
//     singular values say so (report.linear_rank < 12) and a second
//     closed-form start is used as well: R by a weighted Kabsch/Wahba fit of
//     the up directions and of the horizontal offsets between trunk lines,
//     t by least squares of Eqs. (6)-(7) given R.
//  4. Levenberg-Marquardt (Ceres) over (angle-axis, t) on e1..e4 from each
//     start; the lower cost wins. Rows may be weighted (Options::*_weight;
//     defaults 1 = the paper's unweighted sum).
//  5. Noise-derived outlier threshold: sigma = 1.4826 * median of the inlier
//     residuals; a correspondence is an outlier when its residual exceeds
//     max(min_outlier_*, outlier_sigma_factor * sigma); the consensus is
//     re-classified and re-fitted until it is stable.
//  6. Degeneracy: the singular values of the 6-column Jacobian of e1..e4 at
//     the solution (centred coordinates); a ratio below
//     degeneracy_ratio means the transform is not determined (e.g. all trunks
//     on one line, or parallel trunks without a usable ground) -> status
//     kDegenerate.

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/geometry.h"
#include "semantic/semantic_objects.h"

namespace treemorph {

struct InitialTransformOptions {
  // Row weights of the LM refinement: e1 (trunk axes, per radian), e2
  // (ground normals, per radian), e3 (trunk axis distance, per metre), e4
  // (ground plane offset, per metre). 1 = the paper.
  double trunk_axis_weight = 1.0;
  double ground_normal_weight = 1.0;
  double trunk_position_weight = 1.0;
  double ground_offset_weight = 1.0;

  // Trellis poles (beyond the paper; semantic/trellis_pole.h): when both
  // sides found poles, they are matched under the trunks' and grounds'
  // transform (mutual nearest, the back pole's point within
  // pole_match_distance_m of the front pole's axis line) and join the final
  // fit as lines: e1 rows weighted pole_axis_weight (per radian), e3 rows
  // pole_position_weight (per metre). A pole's axis over 1.5-3 m is fixed
  // an order of magnitude better than a trunk's over its 6-10 cm band: on
  // the synthetic `default` rows 0.1-2.5 mrad per side against the truth,
  // the trunk axes 7-19 mrad (bias) with 3-17 mrad of scatter. So the poles
  // set the relative tilt, which the trunks and grounds cannot
  // (bench/RESULTS.md, session 11). A pair off by more than the outlier
  // thresholds after the fit is rejected ("pole:P-01~P-02").
  bool use_poles = true;
  double pole_axis_weight = 10.0;
  double pole_position_weight = 1.0;
  double pole_match_distance_m = 0.5;

  // The trellis plane (beyond the paper; semantic/trellis_plane.h): when
  // both sides found the vertical plane of their wires, its normal joins
  // the final fit (after the poles) as one more normal, weighted by its
  // measured noise against the trunk axes' (the e1 rows' noise estimated
  // from their residuals, sigma_angle): trunk_axis_weight x sigma_angle /
  // sqrt(tilt_sigma_front^2 + tilt_sigma_back^2). The wires span metres of
  // row and more than a metre of height, so the plane's tilt about the row
  // axis sets the relative roll that the trunk bands and ground patches
  // leave unobserved. Its offset is left to the trunks (offset weight 0).
  // A plane that pushes any trunk, ground or pole beyond the outlier
  // thresholds is rejected ("trellis:plane").
  // Off by default: on the synthetic `default` rows the plane of the wires'
  // depth points is known to only 1.1-1.9 mrad per side (their depth is
  // smeared 14-20 mm across the row by mixed pixels), and it moved the
  // relative roll by +3.3 mrad the wrong way on seed 2 (2.9 -> 6.3 mrad
  // against the truth; 4.1 -> 1.4 mrad on seed 3): the smear differs with
  // the wire's height and sides, a bias of mrad that its sigma does not
  // cover (bench/RESULTS.md, 2026-12-22).
  bool use_trellis_plane = false;

  // Robust consensus (step 2). Initial inlier thresholds of a hypothesis.
  bool robust = true;
  // Distances are generous on purpose: accumulated drift leaves cm-level
  // (up to ~0.15 m on a long row) residuals that semantic BA must fix, while
  // a swapped tree id is off by a tree spacing (~1 m).
  double inlier_distance_m = 0.1;  // trunk axis distance / ground offset
  double inlier_angle_deg = 10.0;  // trunk axis / ground normal angle
  int max_hypotheses = 2000;       // beyond: random minimal sets (seeded)
  uint64_t seed = 1;
  // Final threshold (step 5): max(min_outlier_*, factor * sigma).
  double outlier_sigma_factor = 5.0;
  double min_outlier_distance_m = 0.25;
  double min_outlier_angle_deg = 3.0;

  int max_num_iterations = 100;  // LM
  // Relative singular value threshold of the rigid Jacobian (step 6) and of
  // A (report only).
  double degeneracy_ratio = 1e-6;
  double linear_rank_ratio = 1e-8;

  // Optional "up" direction of each side's world frame (unit or not), used
  // only to orient axes when a side has no tree with both trunk and ground.
  std::optional<Eigen::Vector3d> front_up_hint;
  std::optional<Eigen::Vector3d> back_up_hint;

  void Check() const;  // std::invalid_argument naming the field
};

enum class InitialTransformStatus {
  kOk,
  kInsufficient,  // fewer than two trunks or no ground on both sides
  kDegenerate,    // geometry does not determine the transform
};
const char* InitialTransformStatusName(InitialTransformStatus s);

// One trunk or ground correspondence and its residuals under the result.
struct CorrespondenceResidual {
  std::string tree_id;
  std::string kind;       // "trunk", "ground", "pole" (tree_id "P-01~P-02":
                          // front pole ~ back pole) or "trellis"
  double angle_deg = 0;   // angle between R n and n' (e1 / e2)
  double distance_m = 0;  // |e3| (back axis point to front axis line) or |e4|
  bool inlier = true;
  std::string reason;  // why it was rejected (empty for inliers)
};

struct InitialTransformReport {
  size_t num_trunk_pairs = 0;
  size_t num_ground_pairs = 0;
  size_t num_hypotheses = 0;
  Eigen::VectorXd linear_singular_values;  // of A (centred), descending
  int linear_rank = 0;                     // numerical rank of A (of 12)
  std::string start;  // "linear" or "geometric": the start that won
  double initial_cost = 0, final_cost = 0;  // LM, 0.5 * sum of squares
  int num_iterations = 0;
  Eigen::Matrix<double, 6, 1> rigid_singular_values =
      Eigen::Matrix<double, 6, 1>::Zero();
  double sigma_distance_m = 0, sigma_angle_deg = 0;  // noise estimates
  double threshold_distance_m = 0, threshold_angle_deg = 0;
  size_t num_pole_pairs = 0;       // matched
  size_t num_pole_pairs_used = 0;  // in the final fit
  // The trellis plane: "used", "rejected", "not_found_front", ... or "off".
  std::string trellis_plane = "off";
  double trellis_weight = 0;          // of its normal rows
  double trellis_sigma_rad = 0;       // both sides' tilt sigmas combined
  double trellis_roll_change_mrad = 0;  // about the row axis, by the plane
  std::vector<std::string> flipped;  // axes/normals whose sign was flipped
  std::string ToString() const;
};

struct InitialTransformResult {
  InitialTransformStatus status = InitialTransformStatus::kInsufficient;
  std::string message;  // human-readable reason when status != kOk
  Rigid3d front_from_back;
  std::vector<CorrespondenceResidual> residuals;  // every correspondence
  std::vector<std::string> rejected;  // "trunk:T-03", "ground:T-03", ...
  InitialTransformReport report;
  bool ok() const { return status == InitialTransformStatus::kOk; }
};

// A correspondence in the form the equations use, axes already oriented.
struct LineCorrespondence {  // trunk: n_d, O_d on both sides
  std::string tree_id;
  Eigen::Vector3d back_axis, back_origin, front_axis, front_origin;
};
struct PlaneCorrespondence {  // ground: n_p, O_p on both sides
  std::string tree_id;
  Eigen::Vector3d back_normal, back_origin, front_normal, front_origin;
};

// The matrix A and vector b exactly as printed in the paper: per trunk the
// three rows of Eq. (5), per ground the three rows of Eq. (5), per trunk the
// three rows of Eq. (6), per ground the row of Eq. (7), in this order (all
// trunks' Eq. (5) rows first, then all grounds', ...). A x = b for
// x = [r1; r2; r3; t] when (R, t) satisfies Eqs. (5)-(7).
void BuildLinearSystem(const std::vector<LineCorrespondence>& trunks,
                       const std::vector<PlaneCorrespondence>& grounds,
                       Eigen::MatrixXd* a, Eigen::VectorXd* b);

// R (nearest rotation in the Frobenius norm, det +1) of a 3x3 matrix.
Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& m);

// Step 1 only: the oriented correspondences (exposed for tests).
void CollectCorrespondences(const SideSemantics& front,
                            const SideSemantics& back,
                            const InitialTransformOptions& options,
                            std::vector<LineCorrespondence>* trunks,
                            std::vector<PlaneCorrespondence>* grounds,
                            std::vector<std::string>* flipped);

// Throws std::invalid_argument for bad options only; geometry problems are
// reported in the result's status.
InitialTransformResult EstimateInitialTransform(
    const SideSemantics& front, const SideSemantics& back,
    const InitialTransformOptions& options = {});

// JSON of a result (the output of `treemorph align_sides`):
// {"status", "message", "front_from_back": {"rotation": 3x3 rows,
//  "translation": [x,y,z]}, "residuals": [...], "rejected": [...],
//  "report": {...}}.
std::string InitialTransformToJson(const InitialTransformResult& result);
// Reads front_from_back and rejected from such a file. Throws InputError
// naming the file when it is malformed, has status other than "ok", or the
// rotation is not a rotation.
struct InitialTransformFile {
  Rigid3d front_from_back;
  std::vector<std::string> rejected;
};
InitialTransformFile ReadInitialTransform(const std::string& path);

}  // namespace treemorph
