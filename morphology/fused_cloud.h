#pragma once

// The merged dense cloud of a row (the `fuse_cloud` stage; input of
// measure_trees, Sec. "Measuring Tree Morphology"): every registered frame
// of both sides back-projected with its merged pose, each point coloured by
// its pixel, averaged per cubic voxel (VoxelAccumulator), then the points
// that the frames of either side see through removed
// (semantic/free_space_filter.h). Memory follows the number of occupied
// voxels and never holds more than one frame's images. Each voxel keeps the
// side that gave most of its points (PointCloud::sides: 0 front, 1 back),
// with which measure_trees registers the two sides of each tree.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "colmap_ext/row_model.h"
#include "morphology/ply_io.h"
#include "semantic/free_space_filter.h"

namespace treemorph {

// Mean position and colour of the points of each voxel, in an
// open-addressing hash (linear probing, grown at 70% load) of 22-byte slots:
// the voxel index relative to the first point's voxel (3 x 16 bits, i.e.
// +-32767 voxels = +-327 m at 1 cm; points beyond are dropped and counted),
// the running mean of the position within the voxel (3 x 16-bit fixed point,
// 1/65535 of the voxel) and of the colour (3 x 16-bit, 1/256 of a level),
// the count and the back side's count (saturating at 65535; the means then
// become moving averages).
class VoxelAccumulator {
 public:
  explicit VoxelAccumulator(double voxel_m);

  void Add(const Eigen::Vector3d& x, const uint8_t rgb[3], bool back);

  size_t size() const { return size_; }
  size_t num_out_of_range() const { return num_out_of_range_; }
  size_t bytes() const { return slots_.capacity() * sizeof(Slot); }

  // The voxels as a cloud (in table order); the table is freed on the way.
  PointCloud TakeCloud();

 private:
  struct Slot {
    uint16_t key[3] = {0, 0, 0};
    uint16_t mean[3] = {0, 0, 0};
    uint16_t rgb[3] = {0, 0, 0};
    uint16_t n = 0;  // 0 = empty slot
    uint16_t n_back = 0;
  };
  static_assert(sizeof(Slot) == 22, "compact voxel slot");

  Slot& Find(const uint16_t key[3]);
  void Grow();

  double voxel_m_;
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
  bool has_origin_ = false;
  std::vector<Slot> slots_;
  size_t size_ = 0;
  size_t num_out_of_range_ = 0;
};

struct FuseCloudOptions {
  double voxel_m = 0.01;  // voxel edge of the averaging
  int frame_stride = 1;   // every n-th registered frame of each side
  double min_depth_m = 0.1, max_depth_m = 4.0;  // depth pixels kept
  bool free_space_filter = true;
  int free_space_stride = 1;  // test against every n-th fused frame
  // min/max_depth_m are taken from above (FreeSpace()).
  FreeSpaceFilterOptions free_space;
  // free_space with the depth range above.
  FreeSpaceFilterOptions FreeSpace() const;
  void Check() const;  // std::invalid_argument naming the field
};

struct FusedSideStats {
  Side side = Side::kFront;
  size_t num_used = 0;          // frames back-projected
  size_t num_raw_fallback = 0;  // refined depth wanted, raw used
  size_t num_no_depth = 0;      // frames without depth, skipped
  size_t voxels_after = 0;      // occupied voxels after this side
};

struct FusedCloud {
  PointCloud cloud;
  std::vector<FusedSideStats> sides;  // in the order given
  size_t num_points_in = 0;           // depth points averaged
  size_t num_fused = 0;               // voxels before the free-space filter
  size_t num_out_of_range = 0;        // points beyond +-32767 voxels
  size_t table_bytes = 0;             // the voxel table at its largest
  int num_free_space_views = 0;       // 0 without the filter
};

// Throws std::invalid_argument for bad options; InputError naming
// `model_path` when no frame gives a depth point.
FusedCloud FuseMergedCloud(const std::vector<MergedSide>& sides,
                           const FuseCloudOptions& options,
                           const std::string& model_path);

}  // namespace treemorph
