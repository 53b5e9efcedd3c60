#pragma once

// The `build_trees` stage (Sec. "Measuring Tree Morphology", "Trunk
// Diameter"): each tree's trunk and local ground in the merged frame, with
// the trunk diameter of Eq. (8) (morphology/two_sided_trunk.h) from both
// sides jointly and from each side alone; the trees.json of
// morphology/tree_inputs.h that `measure_trees` reads.
//
// Per tree and side:
//   * annotated frames: the side's trunk frame fits and observations
//     (SideSemantics), their trunk polygons from the row's annotations;
//   * trunk points X_p (BuildTreesOptions::trunk_points):
//       tsdf (default): ONE TSDF volume (tsdf_voxel_m) per tree and side
//         fusing the num_fused_frames frames nearest (by pose) to each
//         annotated frame, their depth cropped to within crop_margin_m of
//         the side's trunk cylinder and of the height slice; for every
//         pixel inside each annotated frame's trunk polygon, the first
//         zero crossing of the TSDF along its ray near the trunk
//         (AddFusedSurfacePoints);
//       depth: the (refined) depth pixels inside each annotated polygon;
//       observations: the annotated depth points of the semantics file;
//     all carried into the merged frame with the frames' merged poses;
//   * boundary lines of every annotated frame (Canny + TLS inside the
//     polygon's silhouette band, semantic/trunk_edges.h) as interpretation
//     plane normals.
// Local ground: MeanLocalGround of the two sides' planes. Measurement
// height: the semantics' value (front, else back), else
// measurement_height_m. A tree that cannot be measured still gets its
// trunk (the sides' cylinder) and ground, without a diameter, and its
// status says why; it never stops the row.

#include <cstddef>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/geometry.h"
#include "colmap_ext/row_model.h"
#include "morphology/measure_trees.h"
#include "morphology/two_sided_trunk.h"
#include "semantic/semantic_objects.h"
#include "semantic/trunk_edges.h"
#include "semantic/tsdf.h"

namespace treemorph {

struct BuildTreesOptions {
  // "tsdf", "depth" or "observations" (see above).
  std::string trunk_points = "tsdf";
  // tsdf: frames fused per annotated frame (itself included), chosen by
  // SelectFusionFrames with this rotation weight.
  int num_fused_frames = 10;
  double angle_weight_m_per_rad = 0.5;
  double tsdf_voxel_m = 0.004;
  // tsdf: depth kept within radius + this of the side's trunk and within
  // this of the height slice; also the +- range of the zero-crossing search.
  double crop_margin_m = 0.12;
  double max_depth_m = 3.0;  // farther depth is ignored
  // Above the local ground along the axis, when the semantics give none.
  double measurement_height_m = 0.3;
  // Eq. (8); trunk.use_edges also switches the boundary-line detection.
  TwoSidedTrunkOptions trunk;
  TrunkEdgeOptions edges;
  void Check() const;  // std::invalid_argument naming the field
};

struct BuiltTree {
  TreeInput input;  // what trees.json holds
  // FitTwoSidedTrunk's status, "no_ground", and for a tree not measured
  // from both sides the failing side's reason in parentheses.
  std::string status;
  TwoSidedTrunkResult fit;  // default (no side) when there was no ground
  // "mean of both sides", "one side" or "none".
  std::string ground_source;
};

struct BuildTreesResult {
  std::vector<BuiltTree> trees;  // front's order, then the back's own
  size_t num_unregistered = 0;   // annotated frames not in the merged model
  int num_both = 0, num_one = 0, num_none = 0;
};

// Throws std::invalid_argument for bad options; InputError for unreadable
// row files (depth, colour, annotations).
BuildTreesResult BuildTrees(const MergedSide& front_side,
                            const MergedSide& back_side,
                            const SideSemantics& front,
                            const SideSemantics& back,
                            const BuildTreesOptions& options = {});

// The tree's local ground from the sides' planes: the mean (normals summed
// after turning the back's towards the front's, points averaged) when both
// have one, else the one side's, else nullopt.
std::optional<Plane> MeanLocalGround(const GroundObject* front,
                                     const GroundObject* back);

// The fused surface inside `mask`: along each masked pixel's ray, the
// first +/- zero crossing of the TSDF within +-half_range_m of the camera
// depth z0, found by marching at half a voxel and interpolating linearly;
// carried to the world and appended to *out. (RayCast of the whole image
// would march every ray over the full depth range.)
void AddFusedSurfacePoints(const TsdfVolume& volume, const cv::Mat& mask,
                           const CameraRays& rays,
                           const Rigid3d& world_from_cam, double z0,
                           double half_range_m,
                           std::vector<Eigen::Vector3d>* out);

}  // namespace treemorph
