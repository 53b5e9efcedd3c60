#pragma once

// Poses of a side's frames from a COLMAP model: a model image belongs to
// the frame with the same file stem (the model names images by their path
// relative to SIDE/color/, e.g. "000123.png").

#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/geometry.h"
#include "colmap_ext/reconstruction.h"
#include "colmap_ext/row_dataset.h"

namespace treemorph {

// world_from_camera of every frame (same order as `frames`), nullopt for a
// frame that the model did not register. Throws InputError naming
// `model_path` when two model images share a stem.
std::vector<std::optional<Rigid3d>> FramePosesFromModel(
    const std::vector<Frame>& frames, const Reconstruction& model,
    const std::string& model_path);

}  // namespace treemorph
