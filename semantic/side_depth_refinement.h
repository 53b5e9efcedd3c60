#pragma once

// The `refine_depth` stage of one side (Sec. "Trunk Fitting and Local
// Ground Estimation", depth refinement): which frames are TSDF-refined
// (DepthSequenceRefiner, semantic/depth_refinement.h) and which get the
// floating-pixel filter only, and the refined depth written as 16-bit PNGs
// with the frames' stems.

#include <cstddef>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/geometry.h"
#include "colmap_ext/row_dataset.h"
#include "semantic/depth_refinement.h"

namespace treemorph {

struct SideDepthPlanOptions {
  // "all": TSDF-refine every registered frame; "annotated": only the
  // annotated frames and their annotated_neighbors neighbours on each side
  // (what trunk fitting uses); the others get the floating filter only.
  std::string frames = "all";
  int annotated_neighbors = 0;
  void Check() const;  // std::invalid_argument naming the field
};

// Indices into the side's frames (with depth only).
struct SideDepthPlan {
  std::vector<size_t> registered;     // frames with a pose, in frame order
  std::vector<Rigid3d> poses;         // world_from_camera of `registered`
  std::vector<size_t> refined;        // indices into `registered`
  std::vector<size_t> floating_only;  // frames: floating filter only
  size_t num_floating_only_registered = 0;  // of them registered
};

// `poses`: world_from_camera per frame (FramePosesFromModel), nullopt for a
// frame the model did not register. Throws InputError naming `model_path`
// when no frame with depth is registered.
SideDepthPlan PlanSideDepthRefinement(
    const std::vector<Frame>& frames,
    const std::vector<std::optional<Rigid3d>>& poses,
    const SideDepthPlanOptions& options, const std::string& model_path,
    const std::string& side_dir);

struct SideDepthRefinementReport {
  DepthRefinementReport total;        // over the TSDF-refined frames
  size_t num_written = 0;             // PNGs written
  size_t num_removed_floating_only = 0;  // by the filter on the other frames
  double seconds = 0;
};

// Called after each TSDF-refined frame: (n of total, the frame, its report).
using RefinedFrameCallback = std::function<void(
    size_t n, size_t total, const Frame& frame, const DepthRefinementReport&)>;

// Refines `plan`'s frames of `side` and writes every planned frame's depth
// into `output_dir` (created) as STEM.png in the rig's depth scale; refuses
// (InputError naming output_dir) to write into the row's own depth or colour
// folder.
SideDepthRefinementReport RefineSideDepth(
    const RowDataset& row, Side side, const SideDepthPlan& plan,
    const DepthNoiseModel& noise, const DepthRefinementOptions& options,
    const std::string& output_dir,
    const RefinedFrameCallback& on_frame = nullptr);

}  // namespace treemorph
