#pragma once

// Image pairs of one side chosen from its poses and depth, before any
// matching (Sec. "Single-Side Reconstruction", fast path).
//
// Each frame keeps a coarse depth map (every stride-th pixel). The overlap of
// frame i with frame j is the share of i's depth samples that, moved into j
// by the poses, land inside j's image in front of it and agree with j's own
// coarse depth there (within max_relative_depth_error): the surface both
// frames see, occlusion included. A pair's overlap is the smaller of its two
// directions.
//
// Per frame i the pairs are (i < j):
//  * sequential: j = i + d for d in sequential_offsets (a sparse spread of
//    baselines, short to long) when the pair overlaps by min_overlap;
//  * non-sequential (|i - j| > the largest sequential offset; the other pass
//    of the same side, a return along the row): for every frame, the
//    num_loop_pairs frames before or after it with the largest overlap, at
//    least loop_spacing frames apart (a frame has at most 2 x num_loop_pairs
//    such pairs: its own choices and those of the frames that chose it).
// Candidates come from a hash grid of the camera centres (max_centre_distance_m),
// so the work is linear in the frames for a row of bounded width. Frames far
// apart in time (far_min_offset) form a class of their own, with their own
// quota and a lower overlap bound: the other pass sees the same surface from
// another height, and it is what ties the passes' drift together.

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <optional>
#include <vector>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/geometry.h"

namespace treemorph {

// A coarse depth map: depth[v][u] at pixel (u * stride, v * stride).
struct CoarseDepth {
  int stride = 8;
  cv::Mat depth;  // CV_32F metres, 0 = none
  // From a full-resolution depth map (CV_32F metres).
  static CoarseDepth FromDepth(const cv::Mat& depth_m, int stride,
                               double min_depth_m, double max_depth_m);
};

struct PairSelectionOptions {
  std::vector<int> sequential_offsets = {1, 2, 3, 4, 6, 8};
  int num_loop_pairs = 4;
  int loop_spacing = 3;
  // Frames at least far_min_offset apart in time are "far" (the other pass):
  // num_far_pairs partners per frame with an overlap of far_min_overlap.
  int far_min_offset = 30;
  int num_far_pairs = 4;
  double far_min_overlap = 0.08;
  double min_overlap = 0.2;
  double max_relative_depth_error = 0.1;
  double max_centre_distance_m = 4.0;
  // Overlap is evaluated on every sample_step-th coarse sample per axis.
  int sample_step = 2;
  void Check() const;
};

struct SelectedPair {
  int i = 0, j = 0;  // frame indices, i < j
  double overlap = 0;
  bool sequential = true;
};

// Overlap of frame a into frame b (share of a's samples seen by b).
double DirectedOverlap(const CoarseDepth& a, const Rigid3d& world_from_a,
                       const CoarseDepth& b, const Rigid3d& world_from_b,
                       const CameraIntrinsics& camera,
                       const PairSelectionOptions& options);

// Pairs among the frames with a pose (nullopt = not placed: no pair).
std::vector<SelectedPair> SelectPairs(
    const std::vector<std::optional<Rigid3d>>& world_from_cam,
    const std::vector<CoarseDepth>& depth, const CameraIntrinsics& camera,
    const PairSelectionOptions& options);

}  // namespace treemorph
