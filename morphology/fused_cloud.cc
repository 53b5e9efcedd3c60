#include "morphology/fused_cloud.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>

#include "colmap_ext/error.h"
#include "semantic/tsdf.h"

namespace treemorph {
namespace {

uint64_t Hash(const uint16_t key[3]) {  // splitmix64 finaliser
  uint64_t k = (static_cast<uint64_t>(key[0]) << 32) |
               (static_cast<uint64_t>(key[1]) << 16) | key[2];
  k ^= k >> 30;
  k *= 0xbf58476d1ce4e5b9ull;
  k ^= k >> 27;
  k *= 0x94d049bb133111ebull;
  return k ^ (k >> 31);
}

}  // namespace

VoxelAccumulator::VoxelAccumulator(double voxel_m) : voxel_m_(voxel_m) {
  if (!(voxel_m > 0.0))
    throw std::invalid_argument("VoxelAccumulator: voxel_m must be > 0");
  slots_.resize(1 << 20);
}

void VoxelAccumulator::Add(const Eigen::Vector3d& x, const uint8_t rgb[3],
                           bool back) {
  const Eigen::Vector3d q = x / voxel_m_;
  const Eigen::Vector3d f(std::floor(q.x()), std::floor(q.y()),
                          std::floor(q.z()));
  if (!has_origin_) {
    if (!f.allFinite()) {
      ++num_out_of_range_;
      return;
    }
    origin_ = f;
    has_origin_ = true;
  }
  const Eigen::Vector3d rel = f - origin_;
  if (!rel.allFinite() || rel.cwiseAbs().maxCoeff() > 32767.0) {
    ++num_out_of_range_;
    return;
  }
  uint16_t key[3];
  for (int i = 0; i < 3; ++i)
    key[i] = static_cast<uint16_t>(static_cast<int>(rel(i)) + 32768);
  Slot& s = Find(key);
  if (s.n < 65535) ++s.n;
  if (back && s.n_back < 65535) ++s.n_back;
  const float w = 1.0f / s.n;
  for (int i = 0; i < 3; ++i) {
    const float frac = static_cast<float>(q(i) - f(i)) * 65535.0f;
    s.mean[i] =
        static_cast<uint16_t>(std::lround(s.mean[i] + (frac - s.mean[i]) * w));
    const float c = rgb[i] * 256.0f;
    s.rgb[i] = static_cast<uint16_t>(std::lround(s.rgb[i] + (c - s.rgb[i]) * w));
  }
}

PointCloud VoxelAccumulator::TakeCloud() {
  PointCloud cloud;
  cloud.positions.reserve(size_);
  cloud.colors.reserve(size_);
  cloud.sides.reserve(size_);
  for (const Slot& s : slots_) {
    if (s.n == 0) continue;
    Eigen::Vector3d p;
    std::array<uint8_t, 3> c;
    for (int i = 0; i < 3; ++i) {
      p(i) = (origin_(i) + (static_cast<int>(s.key[i]) - 32768) +
              s.mean[i] / 65535.0) *
             voxel_m_;
      c[i] = static_cast<uint8_t>(std::min(255L, std::lround(s.rgb[i] / 256.0)));
    }
    cloud.positions.push_back(p);
    cloud.colors.push_back(c);
    cloud.sides.push_back(2 * s.n_back > s.n ? 1 : 0);
  }
  std::vector<Slot>().swap(slots_);
  size_ = 0;
  return cloud;
}

VoxelAccumulator::Slot& VoxelAccumulator::Find(const uint16_t key[3]) {
  if (10 * (size_ + 1) > 7 * slots_.size()) Grow();
  const size_t mask = slots_.size() - 1;
  for (size_t i = Hash(key) & mask;; i = (i + 1) & mask) {
    Slot& s = slots_[i];
    if (s.n == 0) {
      for (int j = 0; j < 3; ++j) s.key[j] = key[j];
      ++size_;
      return s;
    }
    if (s.key[0] == key[0] && s.key[1] == key[1] && s.key[2] == key[2]) {
      return s;
    }
  }
}

void VoxelAccumulator::Grow() {
  std::vector<Slot> old;
  old.swap(slots_);
  slots_.assign(old.size() * 2, Slot());
  const size_t mask = slots_.size() - 1;
  for (const Slot& s : old) {
    if (s.n == 0) continue;
    size_t i = Hash(s.key) & mask;
    while (slots_[i].n != 0) i = (i + 1) & mask;
    slots_[i] = s;
  }
}

void FuseCloudOptions::Check() const {
  constexpr const char* kName = "FuseCloudOptions";
  RequireOption(voxel_m > 0.0, kName, "voxel_m", "must be > 0");
  RequireOption(frame_stride >= 1, kName, "frame_stride", "must be >= 1");
  RequireOption(free_space_stride >= 1, kName, "free_space_stride",
                "must be >= 1");
  RequireOption(min_depth_m >= 0.0 && max_depth_m > min_depth_m, kName,
                "max_depth_m", "must be > min_depth_m >= 0");
  FreeSpace().Check();
}

FreeSpaceFilterOptions FuseCloudOptions::FreeSpace() const {
  FreeSpaceFilterOptions f = free_space;
  f.min_depth_m = min_depth_m;
  f.max_depth_m = max_depth_m;
  return f;
}

FusedCloud FuseMergedCloud(const std::vector<MergedSide>& sides,
                           const FuseCloudOptions& o,
                           const std::string& model_path) {
  o.Check();
  FusedCloud out;
  if (sides.empty()) {
    throw InputError(model_path, "no side to fuse");
  }
  const RowDataset& row = *sides.front().row;
  const CameraRays rays(row.rig().color);
  VoxelAccumulator voxels(o.voxel_m);
  for (const MergedSide& s : sides) {
    FusedSideStats st;
    st.side = s.side;
    for (size_t k = 0; k < s.frames.size(); k += o.frame_stride) {
      const Rigid3d world_from_cam = s.cam_from_worlds[k].Inverse();
      const cv::Mat depth = s.Depth(k, &st.num_raw_fallback);
      if (depth.empty()) {
        ++st.num_no_depth;
        continue;
      }
      const cv::Mat bgr = s.row->ReadColor(*s.frames[k]);
      const Eigen::Matrix3d r = world_from_cam.RotationMatrix();
      const Eigen::Vector3d t = world_from_cam.translation;
      for (int v = 0; v < depth.rows; ++v) {
        const float* drow = depth.ptr<float>(v);
        const cv::Vec3b* crow = bgr.ptr<cv::Vec3b>(v);
        for (int u = 0; u < depth.cols; ++u) {
          const double z = drow[u];
          if (!(z > o.min_depth_m) || z > o.max_depth_m) continue;
          const Eigen::Vector2f& ray = rays.ray(u, v);
          const Eigen::Vector3d x_cam(z * ray.x(), z * ray.y(), z);
          const uint8_t rgb[3] = {crow[u][2], crow[u][1], crow[u][0]};
          voxels.Add(r * x_cam + t, rgb, s.side == Side::kBack);
          ++out.num_points_in;
        }
      }
      ++st.num_used;
    }
    st.voxels_after = voxels.size();
    out.sides.push_back(st);
  }
  RequireInput(voxels.size() > 0, model_path,
               "no depth point of any registered frame");
  out.table_bytes = voxels.bytes();
  out.num_out_of_range = voxels.num_out_of_range();
  PointCloud cloud = voxels.TakeCloud();
  out.num_fused = cloud.size();
  if (!o.free_space_filter) {
    out.cloud = std::move(cloud);
    return out;
  }
  // Second pass over the same depth maps: every fused point against every
  // view of both sides.
  FreeSpaceFilter filter(cloud.positions, o.FreeSpace());
  const int stride = o.frame_stride * o.free_space_stride;
  for (const MergedSide& s : sides) {
    for (size_t k = 0; k < s.frames.size(); k += stride) {
      const cv::Mat depth = s.Depth(k);
      if (depth.empty()) continue;
      filter.AddView(rays, s.cam_from_worlds[k], depth);
    }
  }
  const std::vector<bool> keep = filter.Keep();
  for (size_t i = 0; i < keep.size(); ++i) {
    if (!keep[i]) continue;
    out.cloud.positions.push_back(cloud.positions[i]);
    out.cloud.colors.push_back(cloud.colors[i]);
    out.cloud.sides.push_back(cloud.sides[i]);
  }
  out.num_free_space_views = filter.num_views();
  return out;
}

}  // namespace treemorph
