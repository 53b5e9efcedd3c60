#pragma once

// Depth-aware bundle adjustment of one side (Sec. "Single-Side
// Reconstruction", Eq. (2)), and the metric-scale initialisation it needs:
// stock SfM output has an arbitrary scale, the depth term is metric.
//
//  1. CollectDepthObservations: for every 2D point of a registered image that
//     has a 3D point, the measured depth at the keypoint (nearest pixel),
//     kept only when valid and not flying (its 3x3 neighbourhood spans less
//     than flying_pixel_rel_threshold * depth).
//  2. EstimateMetricScale: median of measured / model depth, then a robust
//     (Huber-IRLS) similarity alignment of the model points onto the
//     back-projected keypoints; applied with ApplySimilarity.
//  3. DepthBundleAdjust: Ceres over all poses and points with E_o and E_i
//     (depth_ba_cost_functions.h) under Huber losses; intrinsics fixed by
//     default; the gauge fixed by holding the first image's pose constant
//     (scale is fixed by the depth term).

#include <functional>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "colmap_ext/reconstruction.h"
#include "colmap_ext/rig.h"

namespace ceres {
class CostFunction;
}

namespace treemorph {

struct DepthObservationOptions {
  double min_depth_m = 0.1;
  double max_depth_m = 8.0;
  // A depth pixel is "flying" when the depth range of its 3x3 neighbourhood
  // exceeds this fraction of its depth (mixed pixels at depth edges).
  double flying_pixel_rel_threshold = 0.03;
  void Check() const;
};

// The measured depth at a keypoint (nearest pixel, OpenCV convention): valid
// when inside [min_depth_m, max_depth_m] and not flying (its 3x3
// neighbourhood has no hole and spans at most flying_pixel_rel_threshold x z).
struct KeypointDepth {
  enum Status { kInvalid, kFlying, kValid } status = kInvalid;
  float depth_m = 0;  // set when valid
};
KeypointDepth SampleKeypointDepth(const cv::Mat& depth_m,
                                  const Eigen::Vector2d& uv_opencv,
                                  const DepthObservationOptions& options);

// One keypoint with a valid measured depth.
struct DepthObservation {
  size_t image_index = 0;  // into Reconstruction::images
  point2D_t point2D_idx = 0;
  point3D_t point3D_id = 0;
  Eigen::Vector2d uv_opencv;  // keypoint, OpenCV pixel convention
  double depth_m = 0;         // measured z
  Eigen::Vector3d x_color;    // back-projected point, colour camera frame
};

struct DepthObservationStats {
  size_t num_keypoints_with_point3D = 0;
  size_t num_images_without_depth = 0;
  size_t num_invalid = 0;  // no measurement / out of range / outside image
  size_t num_flying = 0;
  size_t num_used = 0;
};

// Returns the depth map (CV_32F metres, registered to colour, size of the
// colour image) of a model image, or an empty Mat when it has none.
using DepthProvider = std::function<cv::Mat(const ModelImage& image)>;

std::vector<DepthObservation> CollectDepthObservations(
    const Reconstruction& rec, const Rig& rig, const DepthProvider& depth,
    const DepthObservationOptions& options, DepthObservationStats* stats);

struct MetricScaleReport {
  size_t num_observations = 0;
  double median_ratio = 0;              // measured / model depth
  Sim3d world_metric_from_world_model;  // median scale refined by alignment
  double alignment_rms_m = 0;           // after the robust alignment
  size_t num_alignment_inliers = 0;
};

// Metric scale from depth (throws std::runtime_error when fewer than 10
// observations have depth).
MetricScaleReport EstimateMetricScale(const Reconstruction& rec,
                                      const std::vector<DepthObservation>& obs);

// Applies x' = s R x + t to every point and camera pose of `rec`.
void ApplySimilarity(const Sim3d& new_from_old, Reconstruction* rec);

// A COLMAP model camera as CameraIntrinsics (same parameters, COLMAP pixel
// convention), for the reprojection term E_o.
CameraIntrinsics IntrinsicsOf(const ModelCamera& camera);

// The depth residual E_i that fits the rig: the real IR camera, a virtual
// IR camera one stereo baseline to the left, or the 3D fallback
// (depth_ba_cost_functions.h). Shared by the single-side and semantic BA.
struct DepthResidualModel {
  enum Kind { kIr, kPoint3d } kind = kIr;
  CameraIntrinsics ir;
  Rigid3d ir_from_color;
  double focal_px = 0;
  const char* KindName() const {
    return kind == kIr ? "ir_reprojection" : "point_3d";
  }
};
DepthResidualModel MakeDepthResidualModel(const Rig& rig);
// A new cost function (owned by the caller / Ceres problem) for one depth
// observation.
ceres::CostFunction* MakeDepthCost(const DepthResidualModel& model,
                                   const DepthObservation& observation);

// The association gate of E_i (see DepthBundleAdjustmentOptions): whether a
// measured depth is the surface of a 3D point the model puts at z_model in
// that camera, |z_model - z_measured| <= max(gate_sigmas * sigma_z,
// gate_min_m). gate_sigmas <= 0 passes everything. Shared by Eq. (2) and
// the E_i terms of Eq. (9).
bool DepthAssociated(const Rig& rig, double z_model, double z_measured,
                     double gate_sigmas, double gate_min_m,
                     double sigma_disparity_px);

struct DepthBundleAdjustmentOptions {
  double huber_reprojection_px = 1.0;  // Huber threshold of E_o (colour px)
  double huber_depth_px = 1.0;         // Huber threshold of E_i (IR px)
  double depth_weight = 1.0;           // multiplies the E_i residual
  // Association gate of E_i: a depth observation whose measured depth
  // differs from the (scaled) model's depth of its 3D point by more than
  // max(depth_gate_sigmas * sigma_z(z), depth_gate_min_m) is not the same
  // surface (a keypoint on a silhouette whose depth pixel is the other
  // surface, a wrong track) and is left out of E_i. sigma_z(z) = z^2
  // sigma_disparity_px / (f_ir b) with the rig's stereo baseline, else
  // 0.01 z. depth_gate_sigmas 0 disables the gate. The floor must exceed
  // the error of the median-scaled SfM model itself, or the gate confirms
  // the model's own errors by dropping the depths that would correct them:
  // with 3 cm it raised the tiny row's back-side scale error from 0.49 % to
  // 1.78 %; with 10 cm it still removes the other-surface tail of the
  // default row (front ATE 6.4 -> 2.0 mm).
  double depth_gate_sigmas = 3.0;
  double depth_gate_min_m = 0.10;
  double sigma_disparity_px = 0.1;
  bool use_depth = true;               // false: plain reprojection BA
  bool refine_intrinsics = false;      // intrinsics fixed by default
  int max_num_iterations = 100;        // 0: only evaluate the residuals
  // Relative cost decrease at which the solve stops. 1e-5: on the default
  // row's two sides (bench/single_side.md) the Ceres default 1e-6 ran 23 and
  // 73 iterations where 1e-5 stopped after 9 and 11 with the same camera
  // error (ATE 1.99 / 1.99 mm front, 3.80 / 3.81 mm back, scale errors
  // within 0.0001 %): the tail is the row's soft bending mode creeping.
  double function_tolerance = 1e-5;
  int num_threads = 2;
  bool print_progress = true;  // one line per iteration to stdout
  void Check() const;
};

struct DepthBundleAdjustmentReport {
  size_t num_images = 0;
  size_t num_points = 0;
  size_t num_reprojection_residuals = 0;
  size_t num_depth_residuals = 0;
  size_t num_depth_rejected = 0;    // invalid + flying
  size_t num_depth_gated = 0;       // failed the association gate
  std::string depth_residual_kind;  // "ir_reprojection" or "point_3d"
  double rms_reprojection_px_initial = 0, rms_reprojection_px = 0;
  double rms_depth_px_initial = 0, rms_depth_px = 0;  // E_i residual
  double rms_depth_m_initial = 0, rms_depth_m = 0;    // |z_est - z_measured|
  int num_iterations = 0;
  bool converged = false;
  std::string termination;
  double time_s = 0;
  std::string ToString() const;
};

// Runs Eq. (2) in place on `rec` (already metric). `obs` from
// CollectDepthObservations on the same reconstruction.
DepthBundleAdjustmentReport DepthBundleAdjust(
    const Rig& rig, const std::vector<DepthObservation>& obs,
    const DepthBundleAdjustmentOptions& options, Reconstruction* rec);

}  // namespace treemorph
