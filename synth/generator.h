#pragma once

// `treemorph synth`: renders a synthetic two-sided orchard row and writes it
// as a row dataset (docs/row-format.md): rig.json, front/ and
// back/ colour + depth + LabelMe annotations, ground_truth.json. Nothing
// else is written, so the pipeline cannot tell it from a real recording.

#include <functional>
#include <string>
#include <vector>

#include "colmap_ext/labelme.h"
#include "colmap_ext/rig.h"
#include "synth/scene.h"
#include "synth/synth_config.h"

namespace treemorph::synth {

struct GenerateReport {
  int frames_front = 0, frames_back = 0;
  int trunk_annotations = 0, ground_annotations = 0;  // shapes written
  double seconds = 0;                                 // wall time
  std::vector<std::string> warnings;  // e.g. a trunk never fully visible
};

// The rig of the synthetic sensor (OpenCV pixel convention).
Rig MakeRig(const SynthConfig& config);

// Silhouette of a (locally) cylindrical trunk of radius r around the axis
// point `p` (unit axis `a`) seen from camera centre `c`: the two tangent
// points of the circle at p. Returns false when c is inside the cylinder.
bool TrunkSilhouette(const Eigen::Vector3d& c, const Eigen::Vector3d& p,
                     const Eigen::Vector3d& a, double r, Eigen::Vector3d* left,
                     Eigen::Vector3d* right);

// Generates the row into `output_dir` (written as a whole: a half-written
// row never replaces a good one). An existing non-empty folder is an
// InputError unless `overwrite`. `progress` receives one-line messages.
GenerateReport GenerateRow(
    const SynthConfig& config, const std::string& output_dir, bool overwrite,
    const std::function<void(const std::string&)>& progress = nullptr);

// Writes, per tree, the rest positions of the tree's mesh vertices (world
// frame, metres) as `dir/T-NN.ply` with a `part` property (1 lower trunk,
// 2 leader, 3 branch, 4 foliage: synth::Part): the exact geometry behind the
// ground truth's convex hull (foliage vertices) and height, for evaluating a
// segmentation point by point. Kept outside the row dataset, which holds
// only what a real recording could. Returns the number of trees written.
int WriteTruthClouds(const SynthConfig& config, const std::string& dir);

}  // namespace treemorph::synth
