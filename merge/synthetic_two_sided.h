#pragma once

// A small synthetic two-sided row with exact ground truth, for the merge
// stage's tests and benchmarks without rendering: cameras, feature points
// with 2D and depth observations, and the per-side semantic objects (trunk
// cylinders, local grounds, annotated depth points in camera coordinates) as
// the semantic stage would hand them over.
//
// World (= the front side's frame): x along the row, y across (front
// cameras at +y looking at -y, back cameras at -y looking at +y), z up.
// The back side lives in its own frame back_from_world (an arbitrary rigid
// transform, as an SfM frame is). Every random draw comes from one
// std::mt19937_64 seeded with `seed`, in a fixed order.

#include <cstdint>
#include <string>
#include <vector>

#include "colmap_ext/depth_ba.h"
#include "colmap_ext/reconstruction.h"
#include "colmap_ext/rig.h"
#include "semantic/semantic_objects.h"

namespace treemorph {

struct SyntheticTwoSidedOptions {
  int num_trees = 6;
  double tree_spacing_m = 1.0;
  double camera_distance_m = 1.6;  // from the row line
  double camera_height_m = 0.8;
  double camera_pitch_deg = 15.0;  // looking down
  double camera_step_m = 0.2;
  double margin_m = 0.6;             // trajectory beyond the end trees
  int feature_points_per_tree = 60;  // per side
  double pixel_noise_px = 0.3;
  double depth_noise_m = 0.002;
  double semantic_noise_m = 0.001;  // on the annotated depth points
  int semantic_points_per_frame = 40;
  double annotate_within_m = 0.5;  // frames this close (along x) annotate
  double max_tilt_deg = 3.0;
  double ground_t_s_m = 0.003;  // the grounds' slab half-thickness t_s
  // The annotated trunk band (metres along the axis from the base) and its
  // noise: radial (semantic_noise_m) or, when semantic_noise_along_ray_m > 0,
  // along each frame's viewing ray instead, as a depth camera's.
  double trunk_band_min_m = 0.2, trunk_band_max_m = 0.45;
  double semantic_noise_along_ray_m = 0.0;
  // A frame's error common to all its annotated points of one tree (trunk
  // and ground): one offset along the rays per frame and tree, as a depth
  // map's smooth error; 0 = none.
  double semantic_frame_noise_m = 0.0;
  // Dense surface samples per frame, as a fused depth cloud would hold them
  // (for cloud-based baselines such as ICP); 0 = none. Drawn after
  // everything else, so a scene without them is unchanged. Surfaces: the
  // ground of the row strip, each trunk (base to 0.8 m, the half facing the
  // camera) and a porous canopy (fixed leaf points per tree, seen from both
  // sides). Only points in the frame's view (depth 0.3..6 m) are kept; no
  // occlusion; depth noise depth_noise_m along the viewing ray.
  int surface_points_per_frame = 0;
  int canopy_leaves_per_tree = 400;
  uint64_t seed = 1;
  void Check() const;
};

struct SyntheticTree {
  std::string id;
  Eigen::Vector3d base, axis;  // world
  double radius = 0.03;
  double measurement_height_m = 0.3;
  Plane ground;  // world
};

struct SyntheticTwoSidedScene {
  Rig rig;
  Reconstruction front, back;  // front in the world frame, back in its own
  SideSemantics front_semantics, back_semantics;
  std::vector<DepthObservation> front_depth, back_depth;
  Rigid3d back_from_world;
  Rigid3d front_from_back_true() const { return back_from_world.Inverse(); }
  std::vector<SyntheticTree> trees;
  // Per frame (image_name) the dense surface samples in camera coordinates
  // (empty unless surface_points_per_frame > 0).
  std::vector<ObjectObservation> front_surface, back_surface;
};

SyntheticTwoSidedScene MakeSyntheticTwoSidedScene(
    const SyntheticTwoSidedOptions& options = {});

}  // namespace treemorph
