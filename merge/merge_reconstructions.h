#pragma once

// One COLMAP model holding both sides (WORKSPACE/merged/): the front model's
// items first, then the back's; the two must already be in the same world
// frame (the front frame after the initial transformation / semantic BA).
// Image names get the side as a folder prefix ("front/000123.png",
// "back/000123.png"), so they stay unique and point into ROW/SIDE/color/
// when `colmap gui` is given ROW as image path (with a "color/" sub-folder
// layout the names are only labels). Camera, image and point ids are
// renumbered 1..n in that order; tracks and 2D point references are
// remapped accordingly, so the model is valid for stock COLMAP 3.8.

#include <string>

#include "colmap_ext/reconstruction.h"

namespace treemorph {

struct MergeReconstructionsOptions {
  std::string front_prefix = "front/";
  std::string back_prefix = "back/";
};

Reconstruction MergeReconstructions(
    const Reconstruction& front, const Reconstruction& back,
    const MergeReconstructionsOptions& options = {});

}  // namespace treemorph
