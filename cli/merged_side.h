#pragma once

// One side of a row in the merged model of both sides (image names
// "front/NNNNNN.png", "back/..."; WORKSPACE/merged): its registered frames in
// stem order with their merged poses, and the depth map to use for each
// (refined WORKSPACE/SIDE/<depth_subdir>/NNNNNN.png when there, else the
// row's raw depth). Shared by `fuse_cloud` and `build_trees`.

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "colmap_ext/geometry.h"
#include "colmap_ext/reconstruction.h"
#include "colmap_ext/row_dataset.h"

namespace treemorph::cli {

struct MergedSide {
  Side side = Side::kFront;
  const RowDataset* row = nullptr;
  std::vector<const Frame*> frames;      // stem order
  std::vector<Rigid3d> cam_from_worlds;  // merged poses, same order
  std::filesystem::path refined_dir;
  bool use_refined = false;  // refined_dir exists

  // Frame i's depth in metres (CV_32F): refined when that file exists, else
  // raw; empty when the frame has no depth at all. A frame that falls back
  // to raw depth while use_refined counts in *raw_fallback (when given).
  cv::Mat Depth(size_t i, size_t* raw_fallback = nullptr) const;
};

// The side's registered images of `merged`; an image that is not a frame of
// the row is an InputError naming `model_path`.
MergedSide LoadMergedSide(const RowDataset& row, Side side,
                          const Reconstruction& merged,
                          const std::string& model_path,
                          const std::string& workspace,
                          const std::string& depth_subdir);

}  // namespace treemorph::cli
