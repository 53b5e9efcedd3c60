#pragma once

// Automatic trunk detection on one side of a row (beyond the paper, which
// names it future work): the trunks as near-vertical cylinder segments in
// the clear band above the local ground and below the canopy base, along
// the row line, told apart from trellis posts, stakes, weeds and the
// neighbouring rows. The output replaces the hand-drawn LabelMe trunk
// polygons (semantic/trunk_proposals.h draws them from the detections).
//
// DetectTrunks, on a side's posed frames and (refined) depth:
//  1. Points: every depth pixel of a pixel_stride grid in every k-th posed
//     frame (k so that at most max_points are read), in [min_depth_m,
//     max_depth_m], in the side's world frame.
//  2. Up and the ground: the cameras' mean right axis is horizontal (a
//     hand-held or stick camera is not rolled on average), so up lies in
//     the plane across it; the cameras' mean up axis, orthogonalised, is the
//     prior. RANSAC finds the dominant plane whose normal is within
//     max_ground_tilt_deg of the prior and below the cameras; up is its
//     normal. The local ground is a height field over cells of
//     ground_cell_m: the ground_quantile of the heights near the plane in
//     each cell (low enough to see the soil under weeds and beside trunks),
//     the plane where a cell holds too few points.
//  3. Row frame: d along the row (the principal direction of the camera
//     centres across up, oriented along the cameras' right axis, so that the
//     two sides' d are opposite in the world), e = up x d (away from the
//     cameras), origin the mean camera centre.
//  4. Band: the points whose height above the local ground is in
//     [band_bottom_m, band_top_m) (above the weeds, below the canopy), in
//     slabs of slab_m. In each slab the points are binned on a grid of
//     cluster_cell_m across up and split into 8-connected components; a
//     component wider than max_cluster_extent_m (a hedge, a bank) is left
//     out. Components of successive slabs whose centroids are within
//     link_distance_m are linked into stems; a stem must hold components in
//     at least min_slab_fraction of the slabs (a leaf, a weed or a branch is
//     not continuous over the band).
//  5. Fit: an algebraic circle fit of the stem's points across up, then
//     RefineCylinder (three rounds, each keeping the points within 3 robust
//     sigmas of the surface, as the pole fit). A stem is kept when its
//     radius is inside [min_radius_m, max_radius_m] (a bamboo stake is
//     thinner), its axis within max_tilt_deg of up and its RMS distance at
//     most max_rms_m.
//  6. Row line: the stems' across-row offsets vote for the row (the median,
//     then a least-squares line c(s) through the stems within
//     corridor_half_width_m); stems beyond the corridor (the neighbouring
//     rows seen through gaps) are dropped.
//  7. Posts: the stem's cylinder is refitted on the points near its surface
//     from the band's bottom up to post_test_top_m; a post is the same
//     straight surface far above the canopy base (support in most of the
//     slabs of [post_test_bottom_m, post_test_top_m]), a trunk becomes a
//     thin leader among branches.
//     A slab supports the post when the robust spread of its points'
//     distances to the surface is at most post_max_spread_ratio times the
//     band's: the same rigid surface at the same range, not the diffuse
//     spread of a thin leader, its twigs and leaves (measured on `default`:
//     posts 3-6 mm in every slab up to 2.2 m, trunks 6-20 mm above 1 m).
//     The share counts the slabs the cameras saw: a low pass sees a post
//     only up to ~1.3 m. Limitation: a trunk whose canopy base is above
//     the highest point seen is taken as a post; a stem not seen up to
//     post_min_top_m is a trunk (a low capture cannot tell posts apart).
// Stems are sorted along d. Each carries why it was kept; the report
// counts every rejection by reason.

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/geometry.h"

namespace treemorph {

struct TrunkDetectionOptions {
  int pixel_stride = 4;
  int max_points = 2000000;
  double min_depth_m = 0.3;
  double max_depth_m = 4.0;
  // Ground.
  double max_ground_tilt_deg = 30.0;
  double ground_inlier_m = 0.05;  // undulation and bumps of a few cm
  int ground_ransac_iterations = 300;
  double ground_cell_m = 0.25;
  double ground_quantile = 0.1;
  int min_ground_cell_points = 20;
  // Band: above 0.2 m weeds, below the lowest foliage of trained fruit
  // trees (0.6 m and more above the soil).
  double band_bottom_m = 0.22;
  double band_top_m = 0.55;
  double slab_m = 0.05;
  double cluster_cell_m = 0.01;
  int min_cluster_points = 6;
  double max_cluster_extent_m = 0.3;
  double link_distance_m = 0.03;
  double min_slab_fraction = 0.7;
  // Fit. Orchard trunks 3-30 cm in diameter; bamboo stakes 1-2.5 cm.
  double min_radius_m = 0.015;
  double max_radius_m = 0.15;
  double max_tilt_deg = 15.0;
  // A stem's RMS distance must be at most max(max_rms_m, max_rms_sigmas x
  // the depth noise at the range it was seen from): sigma(z) =
  // depth_sigma_at_1m_m z^2 (stereo: z^2 sigma_d / (f b); the CLI takes it
  // from rig.json). 1.6 sigmas: a cylinder's residuals are the depth noise
  // (measured 1.0-1.2 sigma on the rendered rows) plus the fit's share of
  // the flying pixels at its limbs.
  double max_rms_m = 0.006;
  double depth_sigma_at_1m_m = 0.0023;  // D435 at 0.08 px disparity noise
  double max_rms_sigmas = 1.6;
  int min_stem_points = 100;
  // Row line.
  double corridor_half_width_m = 0.3;
  // Posts: a stem is a post when the same cylinder, refitted over
  // [band_bottom_m, post_test_top_m], is a surface in at least
  // post_min_support of the slabs tested above the canopy base. (The
  // radius' taper over those slabs is reported, not used: a post leaning
  // off the refitted axis showed 11 % per metre on `default-s3`.)
  // The slabs tested: above the canopy base of trained fruit trees (0.5-1.2
  // m), where a trunk has become a thin leader among branches and leaves
  // while a post is still the same surface; up to post_test_top_m.
  double post_test_bottom_m = 1.2;
  double post_test_top_m = 2.2;
  double post_slab_m = 0.1;
  double post_max_spread_ratio = 1.5;
  int post_min_slab_points = 10;
  double post_min_support = 0.8;  // of the slabs observed above the band
  // At least this many of the tested slabs must be seen; a stem seen less
  // is a trunk.
  int post_min_observed_slabs = 4;
  // A post is declared only when the cameras saw the stem up to this height
  // above the ground: trained fruit trees branch below it (canopy bases
  // 0.5-1.2 m), so a trunk seen only as high as its clean lower part and
  // thick leader looks like a post. A low capture that never sees this high
  // (no raised pass) cannot tell posts from trunks: every stem is a trunk
  // and the report counts them (post_test_undetermined).
  double post_min_top_m = 1.6;
  // Throws std::invalid_argument naming the bad field.
  void Check() const;
};

struct DetectionFrame {
  std::string stem;
  std::optional<Rigid3d> world_from_camera;
};

enum class StemKind { kTrunk, kPost };
const char* StemKindName(StemKind kind);  // "trunk" / "post"

struct PostTestResult {
  bool is_post = false;
  double support = 0;      // share of the observed tested slabs that are a surface
  double taper_per_m = 0;  // relative radius decrease per metre
  double band_sigma_m = 0; // robust spread of the band's points
  int num_slabs = 0;       // slabs tested (post_test_bottom_m..post_test_top_m)
  int num_observed_slabs = 0;  // ... holding post_min_slab_points points
  double observed_top_m = 0;   // top of the highest observed slab
  bool determined = false;     // observed_top_m >= post_min_top_m
};

struct DetectedStem {
  StemKind kind = StemKind::kTrunk;
  Cylinder cylinder;       // axis up; point on the axis at the ground
  Eigen::Vector3d base;    // axis point on the local ground (= point)
  Eigen::Vector3d ground_normal = Eigen::Vector3d::UnitZ();
  double along_row_m = 0;  // d coordinate of the base
  double across_row_m = 0; // e coordinate of the base (from the row line)
  int num_points = 0;
  int num_slabs = 0;       // of the band's slabs holding the stem
  double rms_m = 0;
  PostTestResult post_test;
};

struct TrunkDetectionReport {
  int num_frames_used = 0;
  int num_points = 0;
  int num_band_points = 0;
  int num_ground_inliers = 0;
  Eigen::Vector3d up = Eigen::Vector3d::Zero();
  Eigen::Vector3d row_direction = Eigen::Vector3d::Zero();
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  double row_line_offset_m = 0;  // c of the row line at s = 0
  double row_line_slope = 0;     // dc / ds
  int num_candidates = 0;        // linked stems tried
  std::map<std::string, int> rejected;  // by reason
  int num_poles = 0;  // stems that are posts
  int num_post_test_undetermined = 0;  // stems not seen up to post_min_top_m
  std::string message;  // why nothing was found, empty otherwise
};

struct TrunkDetectionInput {
  CameraIntrinsics camera;  // colour camera (depth registered to it)
  std::vector<DetectionFrame> frames;
  std::function<cv::Mat(size_t)> load_depth;  // metres, CV_32F, 0 = none
};

// Throws std::invalid_argument for bad options; never for the data (an
// unusable side gives no stems and report->message).
std::vector<DetectedStem> DetectTrunks(const TrunkDetectionInput& input,
                                       const TrunkDetectionOptions& options,
                                       TrunkDetectionReport* report = nullptr);

// The same on points already in the side's world frame, with the camera
// centres and their right and up axes (the first steps above).
std::vector<DetectedStem> DetectTrunksInPoints(
    const std::vector<Eigen::Vector3d>& points,
    const std::vector<Rigid3d>& camera_poses,
    const TrunkDetectionOptions& options, TrunkDetectionReport* report);

}  // namespace treemorph

namespace treemorph {

// One side's detections as handed to the cross-side association
// (WORKSPACE/SIDE/trunk_detections.json, written atomically).
struct SideTrunkDetections {
  std::string side;  // "front" / "back"
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d row_direction = Eigen::Vector3d::UnitX();
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  std::vector<DetectedStem> stems;
  TrunkDetectionReport report;
};

std::string TrunkDetectionsToJson(const SideTrunkDetections& d);
void WriteTrunkDetections(const std::string& path,
                          const SideTrunkDetections& d);
// Throws InputError naming the file and the field.
SideTrunkDetections ReadTrunkDetections(const std::string& path);

}  // namespace treemorph
