#pragma once

// Rigid point-to-point ICP between two point clouds (PCL's
// pcl::IterativeClosestPoint), the cloud-based baseline of the merge
// benchmark (scripts/bench_merge.sh, variant (b): the initial transformation
// followed by ICP of the back side's cloud onto the front side's).
//
// Both clouds are first thinned on a voxel grid (one point per occupied
// voxel, the mean of its points) and centred on the target's centroid
// (float precision); correspondences farther than
// max_correspondence_distance_m are ignored.

#include <cstddef>
#include <vector>

#include "colmap_ext/geometry.h"

namespace treemorph {

struct IcpOptions {
  double voxel_size_m = 0.02;
  double max_correspondence_distance_m = 0.1;
  int max_iterations = 100;
  double transformation_epsilon = 1e-10;
  double euclidean_fitness_epsilon = 1e-12;
  void Check() const;  // std::invalid_argument naming the field
};

struct IcpResult {
  Rigid3d target_from_source;  // identity when ICP did not run
  bool converged = false;
  double fitness_m2 = 0;  // PCL's fitness score (mean squared distance)
  size_t num_source = 0, num_target = 0;  // after the voxel grid
  double time_s = 0;
};

// Voxel-grid thinning: the mean of the points of each occupied voxel, in
// voxel order (deterministic).
std::vector<Eigen::Vector3d> VoxelDownsample(
    const std::vector<Eigen::Vector3d>& points, double voxel_size_m);

// Throws std::invalid_argument for bad options or a cloud with fewer than 3
// points.
IcpResult AlignPointCloudsIcp(const std::vector<Eigen::Vector3d>& source,
                              const std::vector<Eigen::Vector3d>& target,
                              const IcpOptions& options = {});

}  // namespace treemorph
