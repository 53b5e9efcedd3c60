#pragma once

// Depth refinement of Sec. "Trunk Fitting and Local Ground Estimation": the
// raw depth maps of an orchard row are noisy around the frequent occlusions
// between trees and leaves (mixed, "flying" pixels floating in the air).
// Per frame c:
//   1. TSDF fusion (tsdf.h) of the K frames closest to c by pose (default
//      10, c itself included), with the metric poses of the single-side
//      reconstruction; the fused surface is ray-cast into c.
//   2. A raw pixel whose depth differs from the ray-cast depth by more than
//      ConsistencyThreshold(z) is dropped, and so is one whose ray meets no
//      fused surface (its surface was carved away by the other frames).
//   3. Floating-pixel removal (Sotoodeh 2006): a remaining pixel whose 3D
//      point has fewer than `floating_min_neighbors` other points of the
//      frame within `floating_radius_m` is dropped.
// Pixels outside the fusion depth range are not checked by step 2 (they are
// kept, and counted), but still go through step 3.
//
// Pose distance used to choose the K frames (frame i against c):
//   dist = |C_i - C_c| + angle_weight_m_per_rad * angle(z_i, z_c)
// with C the camera centres (metres, world frame) and angle(z_i, z_c) the
// angle between the optical axes (radians): a frame 10 degrees off counts
// like one 8.7 cm away with the default 0.5 m/rad.
//
// Neighbour search for step 3: an exact fixed-radius search on a voxel hash
// grid of cell size = radius (27 cells per query, early exit at the count).
// It is O(N) for the ~300k points of a 640x480 frame, needs no extra library
// (FLANN's kd-tree radius search would give the same answer with a log N
// factor and a build step; PCL costs minutes of compile time).

#include <cstddef>
#include <functional>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include <opencv2/core.hpp>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/geometry.h"
#include "colmap_ext/rig.h"
#include "semantic/tsdf.h"

namespace treemorph {

// Depth noise of the sensor. With a stereo baseline b (rig.json
// stereo_baseline_m) and focal length f (pixels, of the stereo camera) the
// depth noise is sigma_z(z) = z^2 * sigma_disparity_px / (f * b); without
// one, sigma_z(z) = relative_sigma * z.
struct DepthNoiseModel {
  std::optional<double> stereo_baseline_m;
  double focal_px = 0;
  double sigma_disparity_px = 0.1;
  double relative_sigma = 0.01;

  double SigmaZ(double z_m) const;
  // From rig.json: baseline when given, focal length of the IR camera (the
  // stereo camera) when the rig has one, else of the colour camera.
  static DepthNoiseModel FromRig(const Rig& rig,
                                 double sigma_disparity_px = 0.1,
                                 double relative_sigma = 0.01);
};

struct DepthRefinementOptions {
  TsdfOptions tsdf;
  // Frames fused per refined frame (the frame itself included).
  int num_fused_frames = 10;
  double angle_weight_m_per_rad = 0.5;
  // Consistency threshold with the fused depth:
  //   max(min_consistency_threshold_m, consistency_sigmas * sigma_z(z)).
  // The floor covers the fused surface's own error (about a voxel) and
  // small pose errors.
  double consistency_sigmas = 3.0;
  double min_consistency_threshold_m = 0.02;
  // Drop a checked pixel whose ray meets no fused surface.
  bool drop_pixels_without_fused_surface = true;
  // Floating-pixel filter (disabled when floating_min_neighbors is 0): a
  // pixel is floating when fewer than floating_min_neighbors other points
  // lie within r(z) = max(floating_radius_m, floating_noise_sigmas *
  // sigma_z(z), floating_pixel_footprints * z / f) of its point. A fixed
  // radius below the depth noise would call most far pixels floating (at
  // 2 m a 320x240 stereo sensor has sigma_z ~ 2 cm); a flying pixel between
  // surfaces lies many sigma from both.
  double floating_radius_m = 0.02;
  double floating_noise_sigmas = 3.0;
  double floating_pixel_footprints = 2.0;
  int floating_min_neighbors = 5;

  // Throws std::invalid_argument naming the bad field.
  void Check() const;
};

// Counts of one refined frame (pixels).
struct DepthRefinementReport {
  size_t num_valid_input = 0;           // raw pixels with a measurement
  size_t num_unchecked_range = 0;       // outside the TSDF depth range, kept
  size_t num_removed_inconsistent = 0;  // |raw - fused| > threshold
  size_t num_removed_no_surface = 0;    // no fused surface on the ray
  size_t num_removed_floating = 0;      // floating-pixel filter
  size_t num_valid_output = 0;
  int num_fused_frames = 0;
  double fusion_seconds = 0;  // TSDF integration + ray casting
  double filter_seconds = 0;  // comparison + floating filter

  size_t num_removed() const {
    return num_removed_inconsistent + num_removed_no_surface +
           num_removed_floating;
  }
  DepthRefinementReport& operator+=(const DepthRefinementReport& other);
};

// The K frames closest to `target` by the pose distance above, the target
// first, then by increasing distance (ties by index). Throws
// std::invalid_argument when target is out of range or k < 1.
std::vector<size_t> SelectFusionFrames(
    const std::vector<Rigid3d>& world_from_cameras, size_t target, int k,
    double angle_weight_m_per_rad);

// Threshold on |raw - fused| at depth z (metres).
double ConsistencyThreshold(double z_m, const DepthNoiseModel& noise,
                            const DepthRefinementOptions& options);

// Step 2: `raw` and `fused` are CV_32F metres of one size (0 = none).
// Returns the raw depth with the inconsistent pixels set to 0 and fills the
// counts of step 2 in `report`.
cv::Mat RemoveInconsistentPixels(const cv::Mat& raw, const cv::Mat& fused,
                                 const DepthNoiseModel& noise,
                                 const DepthRefinementOptions& options,
                                 DepthRefinementReport* report);

// Step 3, in place: sets to 0 every pixel of `depth_m` (CV_32F metres) whose
// back-projected point (camera frame) has fewer than min_neighbors other
// points within radius_m. Returns the number of pixels removed.
size_t RemoveFloatingPixels(const CameraRays& rays, double radius_m,
                            int min_neighbors, cv::Mat* depth_m,
                            int num_threads = 2);
// The same with a radius per pixel: radius(z, pixel_m), where pixel_m is the
// footprint of one pixel at depth z (metres). Neighbours are searched in an
// image window covering the radius (at most 11 x 11 pixels).
using FloatingRadius = std::function<float(float z_m, float pixel_m)>;
size_t RemoveFloatingPixels(const CameraRays& rays,
                            const FloatingRadius& radius, int min_neighbors,
                            cv::Mat* depth_m, int num_threads = 2);
// The radius of DepthRefinementOptions' floating filter.
FloatingRadius FloatingRadiusOf(const DepthNoiseModel& noise,
                                const DepthRefinementOptions& options);

// Refines the frames of one side. Depth maps are loaded on demand through
// `load_depth(i)` (CV_32F metres of the colour camera's size, registered to
// colour) and kept in a small cache, since consecutive frames share most of
// their fusion frames.
class DepthSequenceRefiner {
 public:
  using DepthLoader = std::function<cv::Mat(size_t index)>;

  DepthSequenceRefiner(const CameraIntrinsics& color,
                       const DepthNoiseModel& noise,
                       const DepthRefinementOptions& options,
                       std::vector<Rigid3d> world_from_cameras,
                       DepthLoader load_depth);

  size_t num_frames() const { return world_from_cameras_.size(); }
  const CameraRays& rays() const { return rays_; }

  // Refined depth (CV_32F metres) of frame `index`, steps 1-3.
  cv::Mat RefineFrame(size_t index, DepthRefinementReport* report);
  // The ray-cast fused depth of frame `index` (step 1 only).
  cv::Mat FusedDepth(size_t index, int* num_fused = nullptr);

 private:
  const cv::Mat& Depth(size_t index);

  CameraRays rays_;
  DepthNoiseModel noise_;
  DepthRefinementOptions options_;
  std::vector<Rigid3d> world_from_cameras_;
  DepthLoader load_depth_;
  std::unordered_map<size_t, cv::Mat> cache_;
};

}  // namespace treemorph
