#pragma once

// Truncated signed distance function (TSDF) volume (Curless and Levoy 1996),
// the fusion step of Sec. "Trunk Fitting and Local Ground Estimation": the
// depth maps of the nearby frames are accumulated in one volume and the
// fused surface is ray-cast back into a frame (depth_refinement.h).
//
// Storage: sparse voxel hashing. Space is cut into blocks of
// kTsdfBlockSize^3 voxels (8^3 = 512 voxels, 8 cm at 1 cm voxels); only the
// blocks within the truncation band of some measured depth pixel are
// allocated, so the memory follows the observed surfaces, not the frustum.
//
// Integration of one depth map (world_from_camera pose, metres):
//   1. every valid pixel (depth in [min_depth_m, max_depth_m]) allocates the
//      blocks that its ray crosses within +-truncation of the measurement;
//   2. every voxel of every block that projects into the image is updated
//      with the projective signed distance sdf = z_measured(pixel) - z_voxel
//      (positive in front of the surface): when -trunc <= sdf, the value
//      tsdf = min(1, sdf / trunc) is averaged in with weight 1 (running
//      weighted mean, weight capped at max_weight). sdf > trunc is observed
//      free space and pulls the voxel to +1 ("space carving"): a surface
//      seen by one frame only (a flying pixel) disappears when the other
//      frames see through it. Voxels behind the surface (sdf < -trunc) and
//      pixels without a measurement are left alone.
// Voxel centres are at (i + 0.5) * voxel_size_m in the world frame.
//
// Ray casting marches along each pixel's ray from min_depth_m to
// max_depth_m, skipping unallocated blocks, and returns the depth z (along
// the optical axis, as the depth maps) of the first +/- zero crossing of the
// trilinearly interpolated TSDF (Interpolate); 0 when the ray meets no
// surface.
//
// Cameras are CameraIntrinsics in the OpenCV pixel convention (rig.json),
// any COLMAP model (undistorted rays are precomputed per pixel).

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <unordered_map>
#include <vector>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/geometry.h"

namespace treemorph {

inline constexpr int kTsdfBlockSize = 8;

struct TsdfOptions {
  double voxel_size_m = 0.01;
  // Truncation distance in voxels (trunc = truncation_voxels * voxel_size_m).
  double truncation_voxels = 4.0;
  // Depth pixels outside this range are not integrated; rays are cast over
  // it.
  double min_depth_m = 0.1;
  double max_depth_m = 3.0;
  // Running weights are capped here (keeps the volume adaptive).
  double max_weight = 64.0;
  // Weight of a free-space observation (sdf > trunc, value +1) relative to a
  // surface observation (weight 1); 0 disables space carving. Below 1 so
  // that a surface voxel at a silhouette, which neighbouring views may see
  // past by a pixel, is not eroded as fast as a floating one.
  double carving_weight = 0.5;
  // Worker threads for integration and ray casting (>= 1).
  int num_threads = 2;

  double truncation_m() const { return truncation_voxels * voxel_size_m; }
  // Throws std::invalid_argument naming the bad field.
  void Check() const;
};

// Per-pixel rays of a camera: for pixel (u, v) the point on the z = 1 plane
// (undistorted), so that X_cam = z * ray(u, v).
class CameraRays {
 public:
  explicit CameraRays(const CameraIntrinsics& camera);
  const CameraIntrinsics& camera() const { return camera_; }
  int width() const { return camera_.width; }
  int height() const { return camera_.height; }
  const Eigen::Vector2f& ray(int u, int v) const {
    return rays_[static_cast<size_t>(v) * camera_.width + u];
  }
  // Pixel of a camera-frame point (model distortion included); false when
  // z <= 0.
  bool Project(const Eigen::Vector3d& x_cam, Eigen::Vector2d* uv) const;

 private:
  CameraIntrinsics camera_;
  bool is_pinhole_ = false;
  double fx_ = 0, fy_ = 0, cx_ = 0, cy_ = 0;
  std::vector<Eigen::Vector2f> rays_;
};

// One depth map to fuse: CV_32F metres (0 = no measurement) and its pose.
struct TsdfFrame {
  const cv::Mat* depth_m = nullptr;
  Rigid3d world_from_camera;
};

class TsdfVolume {
 public:
  explicit TsdfVolume(const TsdfOptions& options);

  const TsdfOptions& options() const { return options_; }

  // Fuses one depth map (CV_32F metres, 0 = no measurement, size of
  // rays.camera()) seen from world_from_camera. Throws std::invalid_argument
  // when the depth map has another size or type.
  void Integrate(const cv::Mat& depth_m, const CameraRays& rays,
                 const Rigid3d& world_from_camera);
  // Fuses several depth maps of one camera: first allocates the blocks of
  // all of them, then updates every block with every frame, so that each
  // frame can carve free space in the blocks of the others whatever the
  // order (the result does not depend on the order up to the weight cap).
  void IntegrateFrames(const std::vector<TsdfFrame>& frames,
                       const CameraRays& rays);
  // The two steps of Integrate, for callers that schedule them.
  void Allocate(const cv::Mat& depth_m, const CameraRays& rays,
                const Rigid3d& world_from_camera);
  void Update(const cv::Mat& depth_m, const CameraRays& rays,
              const Rigid3d& world_from_camera);

  // Ray-cast depth (CV_32F, z along the optical axis in metres, 0 where no
  // surface is met) of the fused surface seen from world_from_camera.
  cv::Mat RayCast(const CameraRays& rays,
                  const Rigid3d& world_from_camera) const;

  // Trilinear TSDF (in [-1, 1]) at a world point, with the weights
  // renormalised over the observed voxels of the eight; false when less than
  // a quarter of the trilinear weight is observed.
  bool Interpolate(const Eigen::Vector3d& x_world, float* tsdf) const;

  size_t num_blocks() const { return blocks_.size(); }
  size_t num_observed_voxels() const;
  void Clear() { blocks_.clear(); }

 private:
  struct Block {
    float tsdf[kTsdfBlockSize * kTsdfBlockSize * kTsdfBlockSize];
    float weight[kTsdfBlockSize * kTsdfBlockSize * kTsdfBlockSize];
  };
  using BlockKey = int64_t;
  static BlockKey Key(int bx, int by, int bz);
  static Eigen::Vector3i KeyToIndex(BlockKey key);

  const Block* FindBlock(BlockKey key) const;
  void CheckDepth(const cv::Mat& depth_m, const CameraRays& rays) const;
  bool InterpolateCached(const Eigen::Vector3d& x_world, float* tsdf,
                         const Block** cache, BlockKey* cache_key) const;
  // Value of voxel (ix, iy, iz) (global voxel index); false when unobserved.
  bool Voxel(const Eigen::Vector3i& index, float* tsdf, const Block** cache,
             BlockKey* cache_key) const;

  TsdfOptions options_;
  std::unordered_map<BlockKey, std::unique_ptr<Block>> blocks_;
};

}  // namespace treemorph
