#pragma once

// A row's frames in a COLMAP model: which frame each model image is, its
// pose, and its depth. A side's model names images by their path relative
// to SIDE/color/ ("000123.png"); the merged model of both sides (WORKSPACE/
// merged) by "front/000123.png", "back/...".

#include <cstddef>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/depth_ba.h"
#include "colmap_ext/geometry.h"
#include "colmap_ext/reconstruction.h"
#include "colmap_ext/row_dataset.h"

namespace treemorph {

// world_from_camera of every frame (same order as `frames`), nullopt for a
// frame that the model did not register. A model image belongs to the frame
// with the same file stem. Throws InputError naming `model_path` when two
// model images share a stem.
std::vector<std::optional<Rigid3d>> FramePosesFromModel(
    const std::vector<Frame>& frames, const Reconstruction& model,
    const std::string& model_path);

// Throws InputError naming `model_path` unless every image of `model` (a
// side's model) is a frame of `side` by file stem: a model of the other
// side or of another row. The message counts them and names one.
void RequireImagesAreFramesOfSide(const RowDataset& row, Side side,
                                  const Reconstruction& model,
                                  const std::string& model_path);

// The raw depth (metres) of the side's frame that a model image names (by
// file name); an empty cv::Mat for a frame without depth. An image that is
// no frame of the side also gets an empty cv::Mat and is counted in
// *num_unknown (the caller decides whether that is an error). `row` and
// `num_unknown` must outlive the provider.
DepthProvider RowDepthProvider(const RowDataset& row, Side side,
                               size_t* num_unknown);

// One side of a row in the merged model of both sides: its registered
// frames in stem order with their merged poses, and the depth map to use
// for each (refined WORKSPACE/SIDE/<depth_subdir>/NNNNNN.png when there,
// else the row's raw depth). Shared by `fuse_cloud` and `build_trees`.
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

// The side's registered images of `merged`; an image under the side's name
// that is not a frame of the row is an InputError naming `model_path`.
MergedSide LoadMergedSide(const RowDataset& row, Side side,
                          const Reconstruction& merged,
                          const std::string& model_path,
                          const std::string& workspace,
                          const std::string& depth_subdir);

}  // namespace treemorph
