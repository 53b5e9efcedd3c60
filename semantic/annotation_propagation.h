#pragma once

// The annotation aid of Sec. "Trunk Region-of-Interest Selection": the
// trunk points of an annotated frame c (its depth pixels inside the trunk
// polygon, back-projected with the metric pose) are projected into the
// following frames c+1, c+2, ... and enclosed by their convex hull, which
// becomes a proposed trunk polygon. A proposal whose depth pixels are not on
// the annotated trunk (pose or depth errors, an occluding leaf, a polygon
// drifting onto the background) is flagged so that the user re-annotates
// that frame; the others can be accepted without annotation.
//
// Consistency test of a proposal in frame j (all depths z along frame j's
// optical axis, metres):
//   z_proj   = median projected depth of the trunk points in frame j,
//   spread   = (95th - 5th percentile of the projected depths) / 2,
//   a depth pixel inside the polygon is "on the trunk" when
//     |z - z_proj| <= spread + on_trunk_tolerance_m,
//   flagged when: fewer than min_valid_fraction of the polygon's pixels
//   have depth ("no_depth"), or |median(z) - z_proj| > max_median_offset_m
//   ("median_offset"), or the share of pixels off the trunk exceeds
//   max_off_trunk_fraction ("off_trunk").
// Polygons are clipped to the image area ([-0.5, w-0.5] x [-0.5, h-0.5],
// OpenCV pixel convention, as LabelMe); a projection with fewer than
// min_projected_points trunk points inside the image gives no proposal.

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/geometry.h"
#include "colmap_ext/labelme.h"

namespace treemorph {

struct PropagationOptions {
  // Trunk points: polygon depth pixels within this distance of the
  // polygon's median depth (drops background seen through the polygon).
  double max_trunk_depth_deviation_m = 0.25;
  int min_trunk_points = 30;
  int min_projected_points = 30;
  double on_trunk_tolerance_m = 0.05;
  double max_median_offset_m = 0.10;
  double max_off_trunk_fraction = 0.30;
  double min_valid_fraction = 0.20;
  // Use every `point_stride`-th pixel of the polygon (speed).
  int point_stride = 1;

  // Throws std::invalid_argument naming the bad field.
  void Check() const;
};

// One proposed trunk polygon in a following frame.
struct TrunkProposal {
  std::string tree_id;
  std::vector<Eigen::Vector2d> polygon;  // OpenCV pixels, convex, clipped
  int num_projected_points = 0;          // trunk points inside the image
  int num_pixels = 0;                    // pixels inside the polygon
  int num_valid_pixels = 0;              // ... with depth
  int num_on_trunk = 0;
  double projected_depth_m = 0;     // z_proj
  double on_trunk_tolerance_m = 0;  // spread + on_trunk_tolerance_m
  double median_depth_m = 0;        // median z of the valid pixels
  double off_trunk_fraction = 0;
  bool flagged = false;
  std::string reason;  // "ok", "no_depth", "median_offset", "off_trunk"
};

// Trunk points (world frame) of an annotated frame: back-projected depth
// pixels inside `polygon` (depth CV_32F metres, OpenCV pixels).
std::vector<Eigen::Vector3d> TrunkPointsFromPolygon(
    const CameraIntrinsics& camera, const Rigid3d& world_from_camera,
    const cv::Mat& depth_m, const std::vector<Eigen::Vector2d>& polygon,
    const PropagationOptions& options);

// The proposal of `trunk_points_world` in a frame with pose
// world_from_camera and depth `depth_m`; false when too few points project
// into the image (no proposal).
bool ProposeTrunkRegion(const CameraIntrinsics& camera,
                        const Rigid3d& world_from_camera,
                        const cv::Mat& depth_m,
                        const std::vector<Eigen::Vector3d>& trunk_points_world,
                        const std::string& tree_id,
                        const PropagationOptions& options,
                        TrunkProposal* proposal);

// Pixel mask (CV_8U, 255 inside) of a polygon in OpenCV pixels: a pixel is
// inside when its centre is.
cv::Mat PolygonMask(const std::vector<Eigen::Vector2d>& polygon, cv::Size size);

// Convex polygon clipped to the image rectangle [-0.5, w-0.5] x
// [-0.5, h-0.5] (Sutherland-Hodgman).
std::vector<Eigen::Vector2d> ClipPolygonToImage(
    const std::vector<Eigen::Vector2d>& polygon, int width, int height);

// Review image: the colour frame with the proposal's depth pixels on the
// trunk in green and off it in magenta (as the paper's figure), and the
// polygon outline in green (ok) or red (flagged) with the tree id.
cv::Mat DrawProposalOverlay(const cv::Mat& color_bgr, const cv::Mat& depth_m,
                            const std::vector<TrunkProposal>& proposals,
                            const PropagationOptions& options);

// A LabelMe shape "trunk:<tree_id>" with the flag {"proposal": true}.
LabelMeShape ProposalShape(const TrunkProposal& proposal);

}  // namespace treemorph
