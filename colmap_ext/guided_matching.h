#pragma once

// Feature matching guided by depth and a predicted relative pose, and the
// verification of a pair by a metric relative pose (Sec. "Single-Side
// Reconstruction", fast path; see rgbd_sfm.h for the whole chain).
//
// A keypoint with a measured depth is a 3D point in its own camera: under a
// predicted cam2_from_cam1 it lands at a known pixel of image 2, so its match
// is searched among the keypoints within a few pixels of that prediction
// instead of over the whole image (COLMAP 3.8's CPU matcher builds a kd-tree
// per pair and searches both directions). Both directions are searched (the
// keypoints of image 2 with depth land in image 1), each with Lowe's ratio
// test among the candidates, and every keypoint keeps at most one match.
// A keypoint without a valid depth of its own (most SIFT keypoints sit on
// depth edges, where the pixel is flying or a hole) is still bracketed by
// the depths around it: its surface lies between the nearest and the
// farthest valid depth of its neighbourhood. Those two depths map it to a
// segment of the epipolar line in the other image, and its match is
// searched within the radius of that segment.
//
// The pair is then verified by the minimal solver -> RANSAC -> refinement
// chain: P3P in RANSAC on the 3D points of image 1 against the keypoints of
// image 2 (OpenCV's solvePnPRansac on undistorted, normalised coordinates),
// Levenberg-Marquardt on the inliers, one tighter re-match under that pose,
// and the final inlier set: a match is an inlier when its 3D point (from
// whichever image has depth) reprojects within max_error_px into the other
// image, or, without depth on either side, when its Sampson distance to the
// pose's epipolar geometry is within max_error_px.
//
// Pixels here are in the OpenCV convention (top-left pixel centre at 0, 0).

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/database.h"
#include "colmap_ext/geometry.h"

namespace treemorph {

// The features of one frame: keypoints (OpenCV pixels), their SIFT
// descriptors (uint8 x 128 rows, as COLMAP stores them) and the depth measured
// at each keypoint (metres along the optical axis; 0 = none).
struct FrameFeatures {
  std::vector<Eigen::Vector2d> xy;
  DescriptorMatrix descriptors = DescriptorMatrix(0, 128);
  std::vector<float> depth;
  // Optional depth bracket of each keypoint without depth (metres; 0 = none):
  // the nearest and farthest valid depth around it. Empty = no brackets.
  std::vector<float> depth_near, depth_far;

  int size() const { return static_cast<int>(xy.size()); }
  int NumWithDepth() const;
  // Throws std::invalid_argument when the sizes disagree.
  void Check() const;
};

// A uniform grid over the image for radius queries of keypoints.
class KeypointGrid {
 public:
  KeypointGrid(const std::vector<Eigen::Vector2d>& xy, int width, int height,
               double cell_px = 16.0);
  // Indices of the keypoints within `radius` of `centre`.
  void Query(const Eigen::Vector2d& centre, double radius,
             std::vector<int>* out) const;

 private:
  const std::vector<Eigen::Vector2d>* xy_;
  int cols_ = 0, rows_ = 0;
  double cell_ = 16.0;
  std::vector<std::vector<int>> cells_;
};

// Squared L2 distance of two SIFT descriptor rows (uint8 x 128).
int DescriptorDistanceSquared(const uint8_t* a, const uint8_t* b);
// The same, except that the sum may stop (returning a value >= bound) as soon
// as it reaches `bound`: exact below it.
int DescriptorDistanceSquaredBounded(const uint8_t* a, const uint8_t* b,
                                     int bound);

struct GuidedMatchingOptions {
  // Search radius around the predicted pixel (colour pixels).
  double radius_px = 8.0;
  // Lowe's ratio test on the descriptor distance (best < ratio * second),
  // the second best taken among the keypoints within radius_px +
  // ratio_margin_px: the best must be within radius_px and beat all of them.
  // The SIFT keypoints of one textured surface are a few pixels apart, so a
  // margin of a few keypoint spacings sees the look-alikes a repeated
  // texture (leaves) offers. 24 px was chosen on default-s1 (both sides)
  // among 8 / 16 / 24 px and 2x / 3x / 4x the radius (bench/RESULTS.md,
  // session 12); default-s2 was held out.
  double max_ratio = 0.8;
  double ratio_margin_px = 24.0;
  // Absolute bound on the L2 descriptor distance. COLMAP's SIFT descriptors
  // are L2-normalised and scaled to 512 before rounding to uint8, and COLMAP
  // 3.8 accepts matches up to an angle of acos(0.7) (max_distance 0.7 on the
  // dot product), i.e. an L2 distance of sqrt(2 - 2 * 0.7) * 512 = 397.
  double max_descriptor_distance = 397.0;
  // A candidate whose own measured depth differs from the predicted depth by
  // more than this fraction of it is not a candidate (0 = no depth check).
  double max_relative_depth_error = 0.0;
  // A bracketed keypoint whose epipolar segment is longer than this (pixels)
  // is not searched (too many candidates for the ratio test to mean much).
  double max_segment_px = 60.0;
  void Check() const;
};

// Matches of image 1 -> image 2 (rows: keypoint in 1, keypoint in 2) under a
// predicted pose cam2_from_cam1, both images seen by `camera`.
MatchMatrix GuidedMatch(const FrameFeatures& f1, const FrameFeatures& f2,
                        const CameraIntrinsics& camera,
                        const Rigid3d& cam2_from_cam1,
                        const KeypointGrid& grid1, const KeypointGrid& grid2,
                        const GuidedMatchingOptions& options);

// Exhaustive matching with the ratio test and a mutual check, for frames
// without a pose prediction (the fallback path). O(n1 n2).
MatchMatrix ExhaustiveMatch(const FrameFeatures& f1, const FrameFeatures& f2,
                            const GuidedMatchingOptions& options);

struct PairVerificationOptions {
  // Reprojection / Sampson bound of an inlier (colour pixels).
  double max_error_px = 3.0;
  int ransac_iterations = 300;
  double ransac_confidence = 0.9999;
  // A pair with fewer inliers is rejected (COLMAP's min_num_matches is 15).
  int min_num_inliers = 20;
  // The re-match under the estimated pose.
  double rematch_radius_px = 4.0;
  // Share of the verifiable matches that must be inliers.
  double min_inlier_ratio = 0.25;
  void Check() const;
};

struct PairVerification {
  bool success = false;
  Rigid3d cam2_from_cam1;
  MatchMatrix matches;         // the tentative matches after the re-match
  MatchMatrix inlier_matches;  // the verified subset
  double rms_error_px = 0;     // of the inliers
  int num_pnp_inliers = 0;
};

// Estimates cam2_from_cam1 from matches whose image-1 keypoint has depth
// (P3P RANSAC + LM), optionally re-matches under it (when grids are given)
// and classifies every match. `prior` seeds nothing (RANSAC needs none) but is
// returned on failure.
PairVerification VerifyPairWithDepth(const FrameFeatures& f1,
                                     const FrameFeatures& f2,
                                     const CameraIntrinsics& camera,
                                     const MatchMatrix& matches,
                                     const KeypointGrid* grid1,
                                     const KeypointGrid* grid2,
                                     const GuidedMatchingOptions& rematch,
                                     const PairVerificationOptions& options);

// VerifyPairWithDepth in the direction with more keypoints with depth (the
// 3D points come from that image), its result expressed for (f1, f2) either
// way: cam2_from_cam1, matches and inliers with f1's keypoints in column 0.
PairVerification VerifyPairEitherWay(const FrameFeatures& f1,
                                     const FrameFeatures& f2,
                                     const CameraIntrinsics& camera,
                                     const MatchMatrix& matches,
                                     const KeypointGrid& grid1,
                                     const KeypointGrid& grid2,
                                     const GuidedMatchingOptions& rematch,
                                     const PairVerificationOptions& options);

// Levenberg-Marquardt refinement (OpenCV's solvePnPRefineLM) of
// cam_from_points on 3D points and their normalised image coordinates.
Rigid3d RefinePoseLM(const std::vector<Eigen::Vector3d>& points,
                     const std::vector<Eigen::Vector2d>& normalised,
                     const Rigid3d& cam_from_points);

// Reprojection error (pixels) of match (k1, k2) under cam2_from_cam1, from
// whichever keypoint has depth (image 1 first); without depth, the distance
// to the epipolar segment of the keypoints' depth brackets (the larger of the
// two when both have one); the Sampson distance in pixels when neither has
// depth or a bracket. Infinity when a point falls behind a camera.
double MatchError(const FrameFeatures& f1, const FrameFeatures& f2,
                  const CameraIntrinsics& camera, const Rigid3d& cam2_from_cam1,
                  int k1, int k2);

// Essential matrix of cam2_from_cam1: x2^T E x1 = 0 in normalised coordinates.
Eigen::Matrix3d EssentialFromPose(const Rigid3d& cam2_from_cam1);
// Fundamental matrix in COLMAP pixels of a camera's K (distortion ignored):
// F = K^-T E K^-1, with K's principal point in COLMAP's convention.
Eigen::Matrix3d FundamentalFromPose(const Rigid3d& cam2_from_cam1,
                                    const CameraIntrinsics& camera);

}  // namespace treemorph
