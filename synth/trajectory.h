#pragma once

// Camera trajectories of the synthetic captures (world_from_camera poses).
//
// A side is walked along the row at camera_distance_m from the trunk line
// (front at +y looking towards -y, back at -y looking towards +y), at
// camera_height_m above the ground, with smooth seeded hand-held wobble.
// With high_pass, the same sequence then raises the stick (transition) and
// walks back at high_pass_height_m, tilted down by high_pass_tilt_deg, so
// that one sequence sees the trunks and the canopy tops and sequential
// matching links the two passes. With loop, front and back are one
// continuous walk around the row end (front frames first).

#include <string>
#include <vector>

#include "colmap_ext/geometry.h"
#include "synth/scene.h"

namespace treemorph::synth {

enum class PassKind { kLow, kTransition, kHigh, kTurn };

struct CameraSample {
  Rigid3d world_from_camera;
  double time_s = 0;
  PassKind pass = PassKind::kLow;
};

// side_sign: +1 front, -1 back. Returns SideFrameCount(scene, side_sign)
// samples.
std::vector<CameraSample> MakeSideTrajectory(const Scene& scene, int side_sign);
// Loop: 2 * frames_per_side samples, front walk, turn around the row end,
// back walk.
std::vector<CameraSample> MakeLoopTrajectory(const Scene& scene);

// x range walked by one side (side_sign +1 front, -1 back): from the first
// to the last tree that side captures (CaptureConfig::roi_hidden_trees and
// that side's *_skip_*_trees left out), plus start_margin_m beyond a row end
// and 0.3 m beyond a tree that is followed by trees left out. Trees outside
// it are not captured by that side (they may show at the edges of its first
// or last frames). Without one-sided coverage both sides walk the same range.
void CapturedRange(const Scene& scene, int side_sign, double* x0, double* x1);

// Frames of one side's walk: frames_per_side for a side covering the same
// range as without one-sided coverage, otherwise in proportion to its walked
// length (the same walking speed), at least 4.
int SideFrameCount(const Scene& scene, int side_sign);

}  // namespace treemorph::synth
