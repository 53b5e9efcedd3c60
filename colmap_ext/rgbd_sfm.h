#pragma once

// The fast single-side path (Sec. "Single-Side Reconstruction"): poses from
// the row's own depth, image pairs from those poses, matches guided by them,
// all stored in the side's stock COLMAP database so that stock COLMAP
// triangulates (`colmap point_triangulator`) and registers what the odometry
// could not place (`colmap image_registrator`), before `depth_ba` (Eq. (2))
// refines every pose. scripts/reconstruct_side.sh --sfm fast runs the chain;
// --sfm stock is the all-stock reference (sequential matching, mapper).
//
//  1. RGB-D odometry on the SIFT keypoints COLMAP extracted
//     (rgbd_odometry.h);
//  2. pairs from the poses and the frames' coarse depth (pair_selection.h);
//  3. per pair: guided matching under the odometry's relative pose (search
//     radius growing with the frames' distance in time, the odometry's drift
//     between them), P3P RANSAC + LM, a tight re-match, the inliers
//     (guided_matching.h); the pair's two-view geometry is the calibrated one
//     of that metric relative pose;
//  4. a frame the odometry could not place is matched exhaustively with its
//     fallback_neighbours neighbours in time, verified by a fundamental
//     matrix (RANSAC), for stock COLMAP's image_registrator.
//
// Work per frame is bounded (a fixed number of pairs per frame, a few pixels
// of search per keypoint), so the chain is linear in the frames.

#include <string>
#include <vector>

#include "colmap_ext/database.h"
#include "colmap_ext/depth_ba.h"
#include "colmap_ext/pair_selection.h"
#include "colmap_ext/reconstruction.h"
#include "colmap_ext/rgbd_odometry.h"

namespace treemorph {

struct RgbdSfmOptions {
  RgbdOdometryOptions odometry;
  PairSelectionOptions pairs;
  GuidedMatchingOptions matching;
  PairVerificationOptions verification;
  // Guided search radius of a pair (i, j): base + per_frame * |i - j|, at most
  // max.
  double pair_radius_base_px = 8.0;
  double pair_radius_per_frame_px = 1.0;
  double pair_radius_max_px = 40.0;
  // Neighbours in time that an unplaced frame is matched with.
  int fallback_neighbours = 3;
  // Below this share of placed frames the side is not reconstructed by the
  // fast path (RgbdSfmResult::usable is false).
  double min_placed_fraction = 0.5;
  DepthObservationOptions depth;
  // A keypoint without a valid depth is bracketed by the valid depths within
  // this many pixels of it (guided_matching.h); 0 = no brackets (only
  // keypoints with depth are matched).
  int depth_bracket_radius_px = 3;
  int coarse_depth_stride = 8;
  int num_threads = 2;
  void Check() const;
};

// One frame of the side: its database image id and name, features, depth.
struct RgbdSfmFrame {
  image_t image_id = 0;
  camera_t camera_id = 0;
  std::string name;
  FrameFeatures features;
  CoarseDepth coarse_depth;
  bool has_depth = false;
};

// Keypoints and descriptors of every image of `db` (by name order), with the
// keypoint depths from `depth_of(name)` (CV_32F metres, empty = no depth).
std::vector<RgbdSfmFrame> LoadRgbdSfmFrames(
    const Database& db,
    const std::function<cv::Mat(const std::string& name)>& depth_of,
    const RgbdSfmOptions& options);

struct VerifiedImagePair {
  int i = 0, j = 0;  // frame indices
  bool sequential = true;
  bool fallback = false;  // an unplaced frame's pair (fundamental matrix)
  double overlap = 0;
  MatchMatrix matches;     // tentative, (i, j) columns
  TwoViewGeometry geometry;  // for (i, j)
};

struct RgbdSfmResult {
  std::vector<OdometryFrame> odometry;
  std::vector<SelectedPair> selected;
  std::vector<VerifiedImagePair> verified;
  int num_pairs_failed = 0;
  std::vector<std::pair<int, int>> failed;  // frame indices of failed pairs
  int num_fallback_pairs_tried = 0;
  std::vector<int> unplaced;  // frame indices
  bool usable = false;
  double seconds_odometry = 0, seconds_pairs = 0, seconds_matching = 0;
};

RgbdSfmResult RunRgbdSfm(const std::vector<RgbdSfmFrame>& frames,
                         const CameraIntrinsics& camera,
                         const RgbdSfmOptions& options);

// Writes every verified pair's matches and two-view geometry into `db` in one
// transaction (replacing the pairs' rows).
void WriteRgbdSfmPairs(Database& db, const std::vector<RgbdSfmFrame>& frames,
                       const RgbdSfmResult& result);

// The placed frames as a COLMAP model without points (for
// `colmap point_triangulator`): the database's cameras, each placed image
// with its database id and pose.
Reconstruction OdometryModel(const Database& db,
                             const std::vector<RgbdSfmFrame>& frames,
                             const RgbdSfmResult& result);

}  // namespace treemorph
