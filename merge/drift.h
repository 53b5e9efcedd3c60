#pragma once

// Injected trajectory drift of one side, standing for what a long real row
// accumulates on top of SfM (issue 6, "Measure it"): a heading (yaw) error
// growing with the distance travelled plus a slow translation random walk.
//
// Model. Images are taken in name order (= time order). Let c_k be the
// camera centres, s_k the arc length travelled up to frame k, and u the
// side's "up" direction. The drifted trajectory is integrated step by step:
//   theta_k = yaw_deg_per_10m * s_k / 10               (degrees)
//   c'_0 = c_0,  c'_k = c'_{k-1} + R_u(theta_k) (c_k - c_{k-1}) + w_k,
//   w_k ~ N(0, walk_sigma_m_per_sqrt_m^2 * |c_k - c_{k-1}| * I)   (seeded)
// and each frame's orientation turns with it: world_from_cam'_k =
// D_k * world_from_cam_k with D_k = (R_u(theta_k), c'_k - R_u(theta_k) c_k),
// the smooth world correction of frame k.
//  * Camera poses: as above.
//  * 3D points: each point moves with the correction D_k of the earliest
//    frame of its track (the frame that first observed it, as an
//    incremental SfM would place it); a point without a track moves with
//    the frame whose centre is nearest.
//  * Semantics of the side: observations are in camera coordinates and
//    follow their frames automatically; the fitted cylinders and planes are
//    moved with their observing frames (MoveSemanticsWithCameras, the mean
//    correction of those frames).
// `up`: the side's up direction; when unset, the mean of the cameras' -y
// axes in the world (cameras are held upright along a row).

#include <cstdint>
#include <optional>
#include <vector>

#include "colmap_ext/reconstruction.h"
#include "semantic/semantic_objects.h"

namespace treemorph {

struct DriftOptions {
  double yaw_deg_per_10m = 1.0;
  double walk_sigma_m_per_sqrt_m = 0.002;
  uint64_t seed = 1;
  std::optional<Eigen::Vector3d> up;
  void Check() const;  // std::invalid_argument naming the field
};

struct DriftReport {
  size_t num_images = 0;
  size_t num_points = 0;
  double path_length_m = 0;
  double final_yaw_deg = 0;
  double max_camera_displacement_m = 0;  // max |c'_k - c_k|
  // World correction of every image (by image id), new_world_from_old_world.
  std::vector<std::pair<image_t, Rigid3d>> corrections;
};

// Applies the drift in place to `rec` and (when not null) to `semantics`.
// Throws std::invalid_argument for bad options.
DriftReport InjectDrift(const DriftOptions& options, Reconstruction* rec,
                        SideSemantics* semantics);

}  // namespace treemorph
