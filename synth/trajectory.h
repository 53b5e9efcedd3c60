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

// side_sign: +1 front, -1 back. Returns frames_per_side samples.
std::vector<CameraSample> MakeSideTrajectory(const Scene& scene, int side_sign);
// Loop: 2 * frames_per_side samples, front walk, turn around the row end,
// back walk.
std::vector<CameraSample> MakeLoopTrajectory(const Scene& scene);

// x range of the captured region (trees outside it are never seen).
void CapturedRange(const Scene& scene, double* x0, double* x1);

}  // namespace treemorph::synth
