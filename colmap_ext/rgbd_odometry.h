#pragma once

// Per-side camera poses from the row's own depth (Sec. "Single-Side
// Reconstruction", fast path): RGB-D visual odometry on the side's SIFT
// keypoints.
//
// Frame i is placed against the last placed frame r:
//  1. predict cam_i_from_cam_r by constant velocity (the motion r-1 -> r
//     repeated), search each keypoint's match within track_radius_px of its
//     predicted pixel (guided_matching.h), and verify by P3P RANSAC + LM on
//     the 3D points of whichever of the two frames has more keypoints with
//     depth;
//  2. when that fails (a jerk of the stick, a frame without texture), match
//     exhaustively with the ratio test and verify again (relocalisation);
//  3. local window refinement: the keypoints of the placed frames
//     window_offsets back (only those with depth), moved into the world by
//     their poses, are re-matched under the new pose (refine_radius_px) and
//     the pose is refined by LM on all of them, with a reprojection gate. A
//     point seen from several frames back ties the new pose to a longer
//     baseline than the last frame alone, which slows the drift.
//
// A frame that cannot be placed is reported as such (path kUnplaced); the
// next frame is still tried against the last placed one. Wind moves leaves by
// millimetres; RANSAC's 3 px gate at 1-2 m is 5-10 mm, and trunks, posts and
// ground carry most of the features, so the leaves do not steer the pose.
//
// The world frame is the first placed frame's camera frame; units are the
// depth's (metres).

#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/guided_matching.h"

namespace treemorph {

struct RgbdOdometryOptions {
  double track_radius_px = 40.0;
  double refine_radius_px = 6.0;
  // Placed frames (counted back from the new one) whose points refine it.
  std::vector<int> window_offsets = {1, 2, 3, 5, 8, 13};
  // A frame whose best verification has fewer inliers is not placed.
  int min_num_inliers = 30;
  bool relocalise_exhaustively = true;
  GuidedMatchingOptions matching;
  PairVerificationOptions verification;
  void Check() const;
};

enum class OdometryPath { kFirst, kTracked, kRelocalised, kUnplaced };
const char* OdometryPathName(OdometryPath path);

struct OdometryFrame {
  OdometryPath path = OdometryPath::kUnplaced;
  std::optional<Rigid3d> world_from_cam;
  int reference = -1;       // frame it was placed against
  int num_inliers = 0;      // against the reference
  int num_window_points = 0;  // used by the window refinement
  double window_rms_px = 0;
};

// Poses of `frames` (in capture order), all seen by `camera`.
std::vector<OdometryFrame> RunRgbdOdometry(
    const std::vector<FrameFeatures>& frames, const CameraIntrinsics& camera,
    const RgbdOdometryOptions& options);

}  // namespace treemorph
