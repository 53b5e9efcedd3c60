// GCC 12 reports a false -Warray-bounds inside Eigen's SSE code instantiated
// by PCL's SVD transformation estimation; it is not ours to fix.
#pragma GCC diagnostic ignored "-Warray-bounds"
#include "merge/icp_alignment.h"

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>

#include <chrono>
#include <cmath>
#include <map>
#include <stdexcept>
#include <string>
#include <tuple>

#include "merge/initial_transform.h"

namespace treemorph {

void IcpOptions::Check() const {
  auto positive = [](double v, const char* name) {
    if (!(v > 0) || !std::isfinite(v)) {
      throw std::invalid_argument(std::string("IcpOptions.") + name +
                                  " must be positive");
    }
  };
  positive(voxel_size_m, "voxel_size_m");
  positive(max_correspondence_distance_m, "max_correspondence_distance_m");
  positive(transformation_epsilon, "transformation_epsilon");
  positive(euclidean_fitness_epsilon, "euclidean_fitness_epsilon");
  if (max_iterations < 1) {
    throw std::invalid_argument("IcpOptions.max_iterations must be at least 1");
  }
}

std::vector<Eigen::Vector3d> VoxelDownsample(
    const std::vector<Eigen::Vector3d>& points, double voxel_size_m) {
  std::map<std::tuple<long, long, long>, std::pair<Eigen::Vector3d, int>> cells;
  for (const auto& p : points) {
    const std::tuple<long, long, long> key(
        static_cast<long>(std::floor(p.x() / voxel_size_m)),
        static_cast<long>(std::floor(p.y() / voxel_size_m)),
        static_cast<long>(std::floor(p.z() / voxel_size_m)));
    auto& cell = cells[key];
    if (cell.second == 0) cell.first.setZero();
    cell.first += p;
    ++cell.second;
  }
  std::vector<Eigen::Vector3d> out;
  out.reserve(cells.size());
  for (const auto& [key, cell] : cells) out.push_back(cell.first / cell.second);
  return out;
}

IcpResult AlignPointCloudsIcp(const std::vector<Eigen::Vector3d>& source,
                              const std::vector<Eigen::Vector3d>& target,
                              const IcpOptions& options) {
  options.Check();
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<Eigen::Vector3d> src =
      VoxelDownsample(source, options.voxel_size_m);
  const std::vector<Eigen::Vector3d> tgt =
      VoxelDownsample(target, options.voxel_size_m);
  if (src.size() < 3 || tgt.size() < 3) {
    throw std::invalid_argument("ICP needs at least 3 points in each cloud");
  }
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const auto& p : tgt) centre += p;
  centre /= static_cast<double>(tgt.size());
  auto to_pcl = [&](const std::vector<Eigen::Vector3d>& pts) {
    pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(
        new pcl::PointCloud<pcl::PointXYZ>);
    cloud->reserve(pts.size());
    for (const auto& p : pts) {
      const Eigen::Vector3d q = p - centre;
      cloud->push_back(pcl::PointXYZ(static_cast<float>(q.x()),
                                     static_cast<float>(q.y()),
                                     static_cast<float>(q.z())));
    }
    return cloud;
  };
  pcl::IterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ> icp;
  icp.setInputSource(to_pcl(src));
  icp.setInputTarget(to_pcl(tgt));
  icp.setMaxCorrespondenceDistance(options.max_correspondence_distance_m);
  icp.setMaximumIterations(options.max_iterations);
  icp.setTransformationEpsilon(options.transformation_epsilon);
  icp.setEuclideanFitnessEpsilon(options.euclidean_fitness_epsilon);
  pcl::PointCloud<pcl::PointXYZ> aligned;
  icp.align(aligned);

  IcpResult r;
  r.num_source = src.size();
  r.num_target = tgt.size();
  r.converged = icp.hasConverged();
  r.fitness_m2 = icp.getFitnessScore();
  // In centred coordinates x' = M x; in the original ones
  // x' = R x + (centre + t - R centre).
  const Eigen::Matrix4d m = icp.getFinalTransformation().cast<double>();
  const Eigen::Matrix3d rot = NearestRotation(m.block<3, 3>(0, 0));
  const Eigen::Vector3d t = m.block<3, 1>(0, 3);
  r.target_from_source = Rigid3d(rot, centre + t - rot * centre);
  r.time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
          .count();
  return r;
}

}  // namespace treemorph
