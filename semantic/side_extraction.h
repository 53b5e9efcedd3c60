#pragma once

// The semantic objects of one side of a row (Sec. "Trunk Fitting and Local
// Ground Estimation", Eqs. (3)-(4) and the modified RANSAC), from the
// annotated frames, their metric poses and their depth: what
// `treemorph extract_semantics` writes to WORKSPACE/SIDE/semantics.json for
// `treemorph align_sides` and `treemorph semantic_ba`.
//
// Per annotated trunk frame c (a non-proposal "trunk:<tree_id>" polygon):
//   1. Trunk points: the depth pixels inside the polygon whose 3D point also
//      projects inside the polygons of the same tree in the neighbouring
//      frames c-1 and c+1 (the paper's rule). The mask of a neighbour is its
//      own "trunk:<tree_id>" polygon (annotated, or a proposal accepted from
//      `treemorph propagate_annotations`); when frame c-1 (c+1) has none, the
//      nearest earlier (later) frame with one, at most `max_neighbor_gap`
//      frames away, stands in. A neighbour must be registered. Points are
//      mapped with the metric poses (frame c -> world -> neighbour); where no
//      neighbour exists on a side, that side's mask is left out (counted).
//      Optionally (foreground_gate, on by default) pixels well behind the
//      trunk's front are dropped first (see the option).
//   2. FitTrunkFrame (trunk_fit.h): RANSAC cylinder, 2D boundary lines,
//      Ceres refinement of Eq. (4), in frame c's camera coordinates; the
//      result is mapped into the side's world frame.
// Per tree:
//   3. One cylinder from its frames: a robust selection of the frames, then
//      a JOINT REFIT over them (not a plain average of the frame fits). On a
//      6-10 cm band the per-frame axis is well fixed across the image but
//      nearly free towards the camera (the two boundary lines are almost
//      parallel, the depth varies by millimetres), and a boundary line
//      fitted to a background edge tilts it further: measured on `synth
//      --preset default` with ground-truth poses (bench/semantic_synth.md),
//      single-frame axes with the 2D constraints are 46 degrees off on
//      average (depth only: 1.5) while most frame radii are right to a few
//      millimetres, and in about a third of the frames one line end is
//      4-16 px off the true silhouette. So:
//      (a) ok frames whose radius is within max_frame_radius_deviation
//          (relative) of the median are kept;
//      (b) the initial axis is the kept cameras' mean up direction (-y);
//      (c) frames whose axis point (inlier centroid foot, in the band) lies
//          more than max_frame_axis_offset_m off the line through the
//          median point along (b) are dropped;
//      (d) from radius = median of the kept radii and point = mean of their
//          axis points: a depth-only Ceres fit of axis, position and radius
//          to the pooled trunk inliers of the kept frames (world; each
//          frame weighted sqrt(n_eff / N_f) / sigma_d, Huber at 2 sigma_d,
//          as in the single-frame fit): views from several positions fix
//          the tilt; then, with use_2d_constraints, the 2D term of Eq. (4)
//          for every kept frame (the angular distance of its two boundary
//          segments' ends from the cylinder's boundary planes seen from
//          that camera, weight f / edge_sigma_px, Cauchy loss at 2 sigma)
//          is added with the axis held, refining radius and position, the
//          points then without the boundary margin (edge_margin_fraction),
//          as in the single-frame fit.
//      joint_refit = false keeps the initial cylinder of (d). The axis
//      points up (towards the cameras' -y); `point` is the foot of the
//      inliers' centroid until step 5.
//   4. Local ground: the depth points of the tree's "ground:<tree_id>"
//      frames (inside the shape when it is a polygon or rectangle, the whole
//      frame for any other shape type or with GroundRegion::kFrame), within
//      ground_max_axis_distance_m of the trunk axis, pooled in world
//      coordinates; EstimateGroundPlane (ground_plane.h) with the trunk axis
//      as the prior n_d (the modified RANSAC): the tree's axis of step 3 by
//      default, or (ground_prior_from_frame, the paper's literal rule) the
//      axis of the used trunk frame fit nearest (in frame order) to the
//      ground frames, which step 3 shows to be unreliable towards the
//      camera. When the tree has no trunk fit, the mean axis of the side's
//      other trunks stands in (reported). The
//      inlier threshold and t_s are raised to ground_noise_sigmas times the
//      depth noise at the median ground depth when that is larger. Plain
//      RANSAC (use_ground_prior = false) turns both conditions off and
//      orients the normal with the cameras' up direction only.
//   5. With the ground: the trunk point moves to the axis point at
//      measurement_height_m along the axis above the axis' intersection with
//      the ground plane (the definition of ground_truth.json);
//      without it, it stays at the trunk points' centroid and
//      measurement_height_m is unset.
//   7. Trellis poles (beyond the paper; detect_poles): the depth of every
//      pole_frame_stride-th registered frame, every pole_pixel_stride-th
//      pixel (the frame stride grows so that at most pole_max_points are
//      read), in world coordinates; DetectTrellisPoles (trellis_pole.h)
//      along the line of the side's trunks, "up" = their mean axis.
//   6. Observations for semantic BA (Eq. (9)): per trunk frame used in
//      step 3 the trunk points within its fit's inlier threshold, per ground
//      frame the ground points within the plane's inlier threshold, in that
//      frame's camera coordinates, subsampled evenly to max_observation_points.
// A failing frame or tree gets a status and never stops the side.

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/geometry.h"
#include "colmap_ext/labelme.h"
#include "colmap_ext/reconstruction.h"
#include "colmap_ext/row_dataset.h"
#include "semantic/ground_plane.h"
#include "semantic/semantic_objects.h"
#include "semantic/trellis_plane.h"
#include "semantic/trellis_pole.h"
#include "semantic/trunk_fit.h"

namespace treemorph {

// One frame of the side, in frame order.
struct SideFrame {
  std::string stem;        // "000123"
  std::string image_name;  // name in the model ("000123.png"); may be empty
  std::optional<Rigid3d> world_from_camera;  // nullopt = not registered
  std::optional<LabelMeFile> annotation;
};

struct SideExtractionInput {
  std::string side;         // "front" / "back"
  CameraIntrinsics camera;  // colour camera, OpenCV convention
  std::vector<SideFrame> frames;
  // Depth (CV_32F metres, registered to colour, 0 = none) and colour
  // (CV_8UC3 BGR) of frame i; may throw (e.g. InputError for a missing
  // file), which stops the extraction: missing inputs are bad input.
  std::function<cv::Mat(size_t)> load_depth;
  std::function<cv::Mat(size_t)> load_color;
};

// The input of one side of a row dataset: every frame of `side` with its
// pose in `model` (the side's metric COLMAP model read from `model_path`,
// images named by the frames' file names) and its annotation; depth from
// `depth_path`/STEM.png (refined depth) when given, else the row's raw
// depth. Throws InputError naming `model_path` when a model image is no
// frame of the side (wrong side or row), naming `depth_path` when that
// folder does not exist. The returned loaders refer to `row`, which must
// outlive them.
SideExtractionInput SideExtractionInputFromRow(const RowDataset& row,
                                               Side side,
                                               const Reconstruction& model,
                                               const std::string& model_path,
                                               const std::string& depth_path);

enum class GroundRegion {
  kShape,  // the ground shape's polygon / rectangle (else the whole frame)
  kFrame,  // always the whole frame ("only the frame number is recorded")
};

struct SideExtractionOptions {
  TrunkFitOptions trunk;  // per frame; trunk.use_2d_constraints = Eq. (4)
  GroundPlaneOptions ground;
  bool use_ground_prior = true;  // modified RANSAC; false = plain RANSAC
  double measurement_height_m = 0.3;
  bool use_neighbor_masks = true;
  int max_neighbor_gap = 4;
  // Step 1b (before the fit): inside the polygon, depth pixels more than
  // trunk.ransac.max_radius_m + inlier_sigmas sigma_d behind the trunk's
  // front (10th percentile of the polygon's depths) are dropped.
  bool foreground_gate = true;
  bool joint_refit = true;               // step 3 (d)
  bool ground_prior_from_frame = false;  // step 4
  double max_frame_radius_deviation = 0.25;
  double max_frame_axis_offset_m = 0.02;
  GroundRegion ground_region = GroundRegion::kShape;
  double ground_max_axis_distance_m = 1.0;
  double ground_noise_sigmas = 3.0;
  int max_ground_points_per_frame = 20000;  // even pixel subsampling
  int max_observation_points = 200;
  bool detect_poles = true;  // step 7
  PoleDetectionOptions poles;
  int pole_frame_stride = 3;
  int pole_pixel_stride = 4;
  double pole_max_points = 4e6;  // the frame stride grows on long rows
  // Step 8 (beyond the paper): the trellis plane of the wires, from the
  // same depth points as step 7 (semantic/trellis_plane.h).
  bool detect_trellis_plane = true;
  TrellisPlaneOptions trellis;
  int num_threads = 1;
  // Throws std::invalid_argument naming the bad field.
  void Check() const;
};

// One annotated trunk frame.
struct TrunkFrameRecord {
  size_t frame_index = 0;
  std::string stem, tree_id;
  // "ok", a TrunkFitStatusName, "unregistered", "invalid_polygon",
  // "rejected_radius", "rejected_offset", "unused_nine_point" (fitted by
  // the nine-point fallback while other frames of the tree had normals).
  std::string status;
  std::string message;
  int num_neighbor_masks = 0;  // 0-2
  bool has_cylinder = false;   // the fit produced a cylinder
  Cylinder cylinder_world;
  TrunkFitResult fit;            // camera frame (empty for unregistered)
  bool used = false;             // in the tree's cylinder
  double axis_to_tree_deg = -1;  // angle of the frame's axis to the tree's
};

struct TreeExtraction {
  std::string tree_id;
  std::vector<TrunkFrameRecord> frames;
  int frames_used = 0;
  bool joint_refit_ok = false;  // the joint refit ran and converged
  // "ok", "no_trunk_annotation", "no_frame_fit" (no ok frame).
  std::string trunk_status;
  bool has_cylinder = false;
  Cylinder cylinder;  // world; point as in step 5
  std::optional<double> measurement_height_m;
  // Ground: "ok", "no_ground_annotation", "unregistered", "no_trunk_prior",
  // "too_few_points", "no_plane".
  std::string ground_status;
  std::vector<std::string> ground_frames;  // stems used
  // "tree_axis", "frame STEM", "side_mean_axis", "camera_up", "none".
  std::string ground_prior;
  int ground_points = 0;  // pooled points given to RANSAC
  GroundPlaneResult ground;
  double ground_inlier_threshold_m = 0;
  // Angle between the ground normal and the trunk axis (degrees); negative
  // when either is missing.
  double ground_tilt_deg = -1;
};

struct SideExtractionResult {
  SideSemantics semantics;
  std::vector<TreeExtraction> trees;  // sorted by tree id
  int num_frames = 0;
  int num_registered = 0;
  int num_annotated = 0;
  // Annotated frames skipped, by reason ("unregistered", ...).
  std::map<std::string, int> skipped;
  int missing_neighbor_masks = 0;  // sides of trunk frames without a mask
  PoleDetectionReport poles;  // step 7 (semantics.poles holds the poles)
  TrellisPlane trellis;       // step 8 (semantics.trellis_plane when found)
};

// Runs steps 1-6. Throws std::invalid_argument for bad options or input
// (camera, frame count); whatever load_depth / load_color throw propagates.
SideExtractionResult ExtractSideSemantics(const SideExtractionInput& input,
                                          const SideExtractionOptions& options);

// The report (JSON text): per tree its frames with status, diameter, axis,
// point counts and line residuals, the combined cylinder, the ground with
// its status, prior and tilt; the skipped counts.
std::string SideExtractionReportJson(const SideExtractionResult& result,
                                     const SideExtractionOptions& options);

// The depth noise model of the trunk fit, sigma_d(z) = max(min_depth_sigma_m,
// depth_sigma_at_1m_m z^2), at depth z.
double TrunkDepthSigma(const TrunkFitOptions& options, double z_m);

}  // namespace treemorph
