#pragma once

// Which trunk of the front side is which trunk of the back side (beyond the
// paper), without hand annotation.
//
// Why: trunks (and trellis posts) are detected automatically on each side
// of a row, each side in its own metric world frame, and nothing relates
// the two frames. The caller reduces each side to a 1-D sequence of
// objects along the row line (position, radius, post or trunk) in a common
// orientation (the back's positions mirrored), so the sequences differ by
// an unknown shift: s_front = s_back + t + noise (per-side position noise
// of 1-3 cm, a slow drift of 1-2 cm per 10 m, a scale error below 0.5 %).
// The sides may cover different stretches of the row, a trunk may be
// hidden on one side, and posts stand between trees every 3-4 trees;
// posts are landmarks, not trees.
//
// AssociateTrunks:
//  1. Hypotheses: t = s_front[i] - s_back[j] for every pair of the same
//     kind (trunk-trunk, post-post).
//  2. Matching under a mapping s_back -> s_back + t + k (s_back - c): the
//     order-preserving one-to-one matching of same-kind objects within
//     position_gate_m that maximises the score (a maximum-weight
//     non-crossing matching: a chain DP over the candidate pairs).
//  3. Score (nats), a robust log-likelihood ratio. Each object inside the
//     overlap of the two covered stretches ([first, last object] of each
//     side) is seen on the other side with probability q = confidence *
//     (1 - miss_probability):
//       - a matched pair adds log q_f + log q_b + P(r) + R(dr), r the
//         position residual, dr the radius difference, with
//         X(x) = log((1 - eps) N(x; 0, v) / N(x; 0, v_bg) + eps): the
//         ratio of "the same object" to "an unrelated one", eps =
//         outlier_fraction. Position: v = 2 sigma_p^2, v_bg = v + the
//         spacing jitter^2 (the spread of the gaps between consecutive
//         same-kind objects beyond the noise: the residual of a pairing
//         one neighbour off). Radius: v = 2 sigma_r^2, v_bg = v + 2 radius
//         spread^2 (of the row's radii beyond the noise). Both spreads are
//         estimated from the two sides' objects, per kind, so a perfectly
//         regular row or equal radii carry no evidence (P = 0 or R = 0)
//         instead of evidence against a uniform background that the row's
//         regularity does not have;
//       - an unmatched object inside the overlap adds log(1 - q) (a hidden
//         tree is possible but rare), outside it log(uncovered_probability)
//         (the sides record the same row: a small overlap is unlikely);
//       - an unmatched post within the gate of a trunk of the other side
//         adds log(kind_conflict_probability);
//       - the shift is fitted, so P(0) is subtracted once from a hypothesis
//         that pairs anything, and k adds its prior, -k^2 / (2 s_k^2) with
//         s_k = max_scale_error / 2. The null (no shared object) scores
//         log(uncovered_probability) per object.
//  4. Refinement: t = the mean residual of the matched pairs (trunks and
//     posts) at c, the centroid of their back positions, k = their least-
//     squares slope under its prior; re-matched until the pairing repeats.
//  5. Ambiguity: the best hypothesis B against the best alternative A, a
//     hypothesis that pairs an object of B differently (or pairs only
//     objects B leaves unmatched, at a shift more than the gate from B's),
//     or the null when higher. margin = score(B) - score(A) is a
//     log-likelihood ratio; confidence = tanh(margin / 2) = 2 P(B | B or A)
//     - 1 under equal priors: 0 for a tie; ambiguous when margin <
//     min_log_margin. Equal hypotheses are never separated silently. With
//     near-regular spacing, equal radii and no posts the shift by one
//     spacing differs only by the spacing jitter over the noise and by the
//     ends of the overlap, so it comes out ambiguous; varying radii and
//     posts resolve it (shifted by one or two spacings a post is unmatched
//     or on a trunk; a shift by a whole post period pairs posts with posts
//     and is told apart only by the posts' offsets in their gaps, the
//     radii and the ends). An ambiguous result still carries the best
//     pairing (ok = true): the caller decides whether to use it.
// Trees (trunks only, never posts) are numbered T-01, T-02, ... (T-001 when
// there are more than 99) in order of their position along the row in the
// front's coordinates (a back-only trunk mapped as in 2).

#include <string>
#include <vector>

#include "semantic/trunk_detection.h"

namespace treemorph {

// One detected object of one side, along the row line.
struct RowObject {
  double position_m = 0;  // along the row (common orientation), metres
  double radius_m = 0;    // >= 0; one side sees half a trunk
  bool is_post = false;   // a trellis post (a landmark, not a tree)
  double confidence = 1;  // of the detection, in [0, 1]
  // How clearly the object is a post (> 0) or a trunk (< 0), e.g. its post
  // test's support minus the threshold; 0 when unknown. Used only by
  // DropOneSidedTrunksAtPosts to settle a kind the two sides disagree on.
  double post_margin = 0;
};

// The objects of one side's trunk detections on the common along-row axis.
// Each side's along-row axis is its cameras' right, so the back side's
// positions are the front's mirrored (mirror = true for the back).
// post_margin: the post test's support less `post_min_support`
// (TrunkDetectionOptions), 0 when the test was not determined.
std::vector<RowObject> RowObjectsFromDetections(
    const SideTrunkDetections& detections, bool mirror,
    double post_min_support = TrunkDetectionOptions().post_min_support);

struct TrunkAssociationOptions {
  // Per-side position noise along the row, 1 sigma (m): the caller's 1-3 cm
  // per side; a pair's residual has sigma sqrt(2) * this (3.5 cm).
  double position_sigma_m = 0.025;
  // Two objects pair only within this distance (m). Below half of
  // min_tree_spacing_m (0.4 of it: then an object has at most one
  // same-kind candidate on the other side) and at least 3 pair sigmas
  // (Check()); 0.2 m is 4.7 pair sigmas at the worst 3 cm per side.
  double position_gate_m = 0.2;
  // Smallest tree spacing of an orchard row (0.5-1.5 m) (m).
  double min_tree_spacing_m = 0.5;
  // Largest relative scale error between the sides, drift included (0.5 %
  // scale + 2 cm per 10 m drift = 0.7 %); the slope k of step 2 has a
  // Gaussian prior of sigma half of this. 0: a pure shift.
  double max_scale_error = 0.007;
  // Per-side radius noise, 1 sigma (m): a half-shell fit, 3-5 mm.
  double radius_sigma_m = 0.004;
  // Fraction of pairs whose position or radius disagrees beyond the noise
  // (a bad fit on one side): each term's floor is log(this).
  double outlier_fraction = 0.05;
  // Probability that an object seen on one side inside the overlap is not
  // detected on the other (occlusion).
  double miss_probability = 0.05;
  // Probability that an object of one side lies beyond the other side's
  // covered stretch, per object: the sides record the same row and cover
  // nearly the same stretch (one side missing its first 2 trees costs
  // 2 log(0.5) = -1.4 nats); a small overlap is unlikely, no overlap (the
  // null) costs every object.
  double uncovered_probability = 0.5;
  // Probability that a post is seen within the gate of a trunk of the
  // other side under the true mapping (a misclassified or missed object).
  double kind_conflict_probability = 0.01;
  // An association needs at least this many matched trunk pairs (1: a
  // single tree on each side is accepted, with a low confidence).
  int min_matched_trees = 1;
  // ambiguous when the best hypothesis beats the best alternative by less
  // than this log-likelihood ratio (nats; log(100): odds of 100 to 1).
  double min_log_margin = 4.605170185988091;
  // DropOneSidedTrunksAtPosts: a post call at least this clear (post_margin)
  // wins a kind conflict outright; 0.1 = 9 of the post test's 10 slabs a
  // surface (chosen on row30's drifted back side, in-sample).
  double clear_post_margin = 0.1;
  // Throws std::invalid_argument naming the bad field.
  void Check() const;
};

struct AssociatedTree {
  std::string id;         // T-01, ... in order along the row
  int front_index = -1;   // into the front input, -1 if not seen there
  int back_index = -1;    // into the back input, -1 if not seen there
  std::string status;     // "both", "front_only", "back_only"
  double position_m = 0;  // front coordinates (a pair: the mean of the two)
  double residual_m = 0;  // s_front - mapped s_back; 0 unless "both"
  // The association's confidence, times for a pair the posterior of
  // "matched" against "both unmatched" (the sigmoid of its gain).
  double confidence = 0;
};

struct TrunkAssociation {
  bool ok = false;             // an association with min_matched_trees
  std::string status_message;  // what was found, or why nothing was
  // s_front = s_back + shift_m + scale_error (s_back - shift_reference_m):
  // shift_m is the mean residual of the matched pairs at the centroid of
  // their back positions.
  double shift_m = 0;
  double shift_reference_m = 0;  // back coordinates
  double scale_error = 0;
  // sqrt((sum r^2 + 2 (2 sigma_p^2)) / (n - p + 2) / n) over the n matched
  // pairs (p = 2 fitted parameters, 1 without the slope): the residual
  // spread pooled with two pseudo-residuals of the model's pair sigma.
  double shift_sigma_m = 0;
  double confidence = 0;      // tanh(margin / 2), in [0, 1)
  bool ambiguous = true;      // margin < min_log_margin
  double best_score = 0;      // nats
  double second_score = 0;    // the best alternative or the null
  double second_shift_m = 0;  // the alternative's shift (= shift_m: null)
  int num_matched_trees = 0;
  int num_matched_posts = 0;
  // The row's regularity as estimated (trunks): the spread of the tree
  // gaps and of the radii beyond the noise (m).
  double spacing_jitter_m = 0;
  double radius_spread_m = 0;
  std::vector<AssociatedTree> trees;  // trunks only, in order along the row
};

// Throws std::invalid_argument naming the side and index of a non-finite
// position, a non-finite or negative radius or a confidence outside [0, 1],
// and on bad options. Empty or post-only sides give ok = false and a
// status_message saying why. O(n_f n_b (n_f + n_b) log n_b).
TrunkAssociation AssociateTrunks(const std::vector<RowObject>& front,
                                 const std::vector<RowObject>& back,
                                 const TrunkAssociationOptions& options = {});

// The two sides disagree on a kind: a trunk seen on one side only stands
// (within options.position_gate_m, through the association's shift and
// scale) where the other side found a post (a side whose poses drifted
// smears a post's surface above the band, or makes a trunk look like one:
// bench/RESULTS.md, issue 22). A post at least clear_post_margin clear, or
// else the side whose post_margin is larger in magnitude, wins: a post
// removes the tree; a trunk makes the tree "both",
// with the other side's object as its trunk there. The trees are then
// numbered again in order. Returns the ids removed (as they were before
// renumbering).
std::vector<std::string> DropOneSidedTrunksAtPosts(
    const std::vector<RowObject>& front, const std::vector<RowObject>& back,
    const TrunkAssociationOptions& options, TrunkAssociation* association);

}  // namespace treemorph
