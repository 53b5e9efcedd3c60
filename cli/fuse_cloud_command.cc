// treemorph fuse_cloud --row_path ROW --workspace WS
//     [--output WS/merged_cloud.ply] [--depth_subdir depth_refined]
//     [--voxel_m 0.01] [--frame_stride 1] [--max_depth_m 4]
//
// The merged dense cloud of a row, the input of `treemorph measure_trees
// --points_path` (Sec. "Measuring Tree Morphology"): every registered frame
// of WS/merged (image names "front/NNNNNN.png", "back/...") is back-projected
// with its merged pose into the merged frame, using the refined depth
// WS/SIDE/<depth_subdir>/NNNNNN.png when that folder exists (per frame; a
// frame missing there falls back to the raw ROW/SIDE/depth and is counted),
// else the raw depth; each point takes the colour of its pixel. Points are
// averaged per voxel (mean position and colour of the points in each cubic
// voxel of edge voxel_m), streamed frame by frame into an open-addressing
// hash of voxels, so memory follows the number of occupied voxels (22-byte
// slots at <= 70% load, then the output cloud) and never holds more than
// one frame's images. A second pass over the same depth maps (every
// --free_space_stride-th frame) removes the voxels that the frames of
// either side see through (semantic/free_space_filter.h): on the default
// synthetic row they are the mixed pixels that each side's camera records
// through the gaps of a crown, a few centimetres outside its far side, and
// they inflated every canopy hull (mean hull error +29 % -> +18 %, alpha
// shape |13.6| -> |9.7| %, bench/RESULTS.md). Each voxel also keeps the
// side that gave most of its points (`side`: 0 front, 1 back): the sides'
// frames agree to a few centimetres only (the semantic BA leaves them free
// to slide inside the trunk slab), and measure_trees registers the two
// sides of each tree along the ground normal before measuring it. Written
// as a binary PLY (x y z float, red green blue uchar, side char;
// morphology/ply_io.h).

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "cli/merged_side.h"
#include "cli/options.h"
#include "colmap_ext/error.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/row_dataset.h"
#include "morphology/ply_io.h"
#include "semantic/free_space_filter.h"
#include "semantic/tsdf.h"

namespace treemorph::cli {
namespace {

namespace fs = std::filesystem;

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
  explicit VoxelAccumulator(double voxel_m) : voxel_m_(voxel_m) {
    slots_.resize(1 << 20);
  }

  void Add(const Eigen::Vector3d& x, const uint8_t rgb[3], bool back) {
    const Eigen::Vector3d q = x / voxel_m_;
    const Eigen::Vector3d f(std::floor(q.x()), std::floor(q.y()),
                            std::floor(q.z()));
    if (!has_origin_) {
      origin_ = f;
      has_origin_ = true;
    }
    const Eigen::Vector3d rel = f - origin_;
    if (rel.cwiseAbs().maxCoeff() > 32767.0 || !rel.allFinite()) {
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
      s.mean[i] = static_cast<uint16_t>(
          std::lround(s.mean[i] + (frac - s.mean[i]) * w));
      const float c = rgb[i] * 256.0f;
      s.rgb[i] =
          static_cast<uint16_t>(std::lround(s.rgb[i] + (c - s.rgb[i]) * w));
    }
  }

  size_t size() const { return size_; }
  size_t num_out_of_range() const { return num_out_of_range_; }
  size_t bytes() const { return slots_.capacity() * sizeof(Slot); }

  // The voxels as a cloud; the table is freed on the way.
  PointCloud TakeCloud() {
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
        c[i] =
            static_cast<uint8_t>(std::min(255L, std::lround(s.rgb[i] / 256.0)));
      }
      cloud.positions.push_back(p);
      cloud.colors.push_back(c);
      cloud.sides.push_back(2 * s.n_back > s.n ? 1 : 0);
    }
    std::vector<Slot>().swap(slots_);
    size_ = 0;
    return cloud;
  }

 private:
  struct Slot {
    uint16_t key[3] = {0, 0, 0};
    uint16_t mean[3] = {0, 0, 0};
    uint16_t rgb[3] = {0, 0, 0};
    uint16_t n = 0;  // 0 = empty slot
    uint16_t n_back = 0;
  };
  static_assert(sizeof(Slot) == 22, "compact voxel slot");

  static uint64_t Hash(const uint16_t key[3]) {  // splitmix64 finaliser
    uint64_t k = (static_cast<uint64_t>(key[0]) << 32) |
                 (static_cast<uint64_t>(key[1]) << 16) | key[2];
    k ^= k >> 30;
    k *= 0xbf58476d1ce4e5b9ull;
    k ^= k >> 27;
    k *= 0x94d049bb133111ebull;
    return k ^ (k >> 31);
  }
  static bool Same(const Slot& s, const uint16_t key[3]) {
    return s.key[0] == key[0] && s.key[1] == key[1] && s.key[2] == key[2];
  }

  Slot& Find(const uint16_t key[3]) {
    if (10 * (size_ + 1) > 7 * slots_.size()) Grow();
    const size_t mask = slots_.size() - 1;
    for (size_t i = Hash(key) & mask;; i = (i + 1) & mask) {
      Slot& s = slots_[i];
      if (s.n == 0) {
        for (int j = 0; j < 3; ++j) s.key[j] = key[j];
        ++size_;
        return s;
      }
      if (Same(s, key)) return s;
    }
  }

  void Grow() {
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

  double voxel_m_;
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
  bool has_origin_ = false;
  std::vector<Slot> slots_;
  size_t size_ = 0;
  size_t num_out_of_range_ = 0;
};

int RunFuseCloud(int argc, char** argv) {
  return RunGuarded("fuse_cloud", [&] {
    std::string row_path, workspace, output, depth_subdir = "depth_refined";
    double voxel_m = 0.01, max_depth_m = 4.0, min_depth_m = 0.1;
    int frame_stride = 1, free_space_stride = 1;
    bool allow_missing_depth = false, free_space = true;
    FreeSpaceFilterOptions fs_options;
    Options options("fuse_cloud",
                    "Back-projects every registered frame's depth (refined "
                    "when WORKSPACE/SIDE/<depth_subdir> exists) with its "
                    "merged pose; coloured, voxel-averaged; removes the "
                    "points that the cameras see through (free-space "
                    "violations); writes a PLY for measure_trees "
                    "--points_path.");
    options.AddRequired("row_path", &row_path, "row dataset (rig.json, sides)");
    options.AddRequired("workspace", &workspace,
                        "workspace holding merged/ (treemorph semantic_ba)");
    options.Add("output", &output, "PLY (default WORKSPACE/merged_cloud.ply)");
    options.Add("depth_subdir", &depth_subdir,
                "refined depth folder under WORKSPACE/SIDE/ (raw depth when "
                "absent)");
    options.Add("voxel_m", &voxel_m, "voxel edge of the averaging (metres)");
    options.Add("frame_stride", &frame_stride,
                "use every n-th registered frame of each side");
    options.Add("min_depth_m", &min_depth_m, "nearer depth pixels are skipped");
    options.Add("max_depth_m", &max_depth_m,
                "farther depth pixels are skipped");
    options.Add("allow_missing_depth", &allow_missing_depth,
                "accept frames without depth (they are skipped)");
    options.Add("free_space_filter", &free_space,
                "remove points that the frames of either side see through "
                "(semantic/free_space_filter.h)");
    options.Add("free_space_stride", &free_space_stride,
                "test against every n-th fused frame");
    options.Add("free_space_margin_m", &fs_options.margin_m,
                "seen-through margin at depth 0 (metres)");
    options.Add("free_space_margin_per_m", &fs_options.margin_per_m,
                "margin growth per metre of depth");
    options.Add("free_space_min_violations", &fs_options.min_violations,
                "views that must see through a point to remove it");
    if (!options.Parse(argc, argv)) return 0;
    if (!(voxel_m > 0.0)) throw std::invalid_argument("--voxel_m must be > 0");
    if (frame_stride < 1)
      throw std::invalid_argument("--frame_stride must be >= 1");
    if (free_space_stride < 1)
      throw std::invalid_argument("--free_space_stride must be >= 1");
    if (!(min_depth_m >= 0.0) || !(max_depth_m > min_depth_m)) {
      throw std::invalid_argument("--max_depth_m must be > --min_depth_m >= 0");
    }
    fs_options.min_depth_m = min_depth_m;
    fs_options.max_depth_m = max_depth_m;
    fs_options.Check();
    if (output.empty()) output = workspace + "/merged_cloud.ply";
    const auto t0 = std::chrono::steady_clock::now();

    RowLoadOptions load;
    load.allow_missing_depth = allow_missing_depth;
    const RowDataset row = RowDataset::Load(row_path, load);
    const std::string model_path = workspace + "/merged";
    const Reconstruction model = ReadModel(model_path);
    const CameraIntrinsics& color = row.rig().color;
    const CameraRays rays(color);

    std::vector<MergedSide> sides;
    for (Side side : {Side::kFront, Side::kBack}) {
      sides.push_back(LoadMergedSide(row, side, model, model_path, workspace,
                                     depth_subdir));
    }

    VoxelAccumulator voxels(voxel_m);
    size_t points_in = 0;
    for (const MergedSide& s : sides) {
      size_t used = 0, raw_fallback = 0, no_depth = 0;
      for (size_t k = 0; k < s.frames.size(); k += frame_stride) {
        const Frame& frame = *s.frames[k];
        const Rigid3d world_from_cam = s.cam_from_worlds[k].Inverse();
        const cv::Mat depth = s.Depth(k, &raw_fallback);
        if (depth.empty()) {
          ++no_depth;
          continue;
        }
        const cv::Mat bgr = row.ReadColor(frame);
        const Eigen::Matrix3d r = world_from_cam.RotationMatrix();
        const Eigen::Vector3d t = world_from_cam.translation;
        for (int v = 0; v < depth.rows; ++v) {
          const float* drow = depth.ptr<float>(v);
          const cv::Vec3b* crow = bgr.ptr<cv::Vec3b>(v);
          for (int u = 0; u < depth.cols; ++u) {
            const double z = drow[u];
            if (!(z > min_depth_m) || z > max_depth_m) continue;
            const Eigen::Vector2f& ray = rays.ray(u, v);
            const Eigen::Vector3d x_cam(z * ray.x(), z * ray.y(), z);
            const uint8_t rgb[3] = {crow[u][2], crow[u][1], crow[u][0]};
            voxels.Add(r * x_cam + t, rgb, s.side == Side::kBack);
            ++points_in;
          }
        }
        ++used;
      }
      std::cout << "fuse_cloud: " << SideName(s.side) << ": " << used
                << " of " << s.frames.size() << " registered frames ("
                << (s.use_refined ? "refined depth " + s.refined_dir.string()
                                  : std::string("raw depth"))
                << (raw_fallback ? ", " + std::to_string(raw_fallback) +
                                       " frames fell back to raw depth"
                                 : std::string())
                << (no_depth ? ", " + std::to_string(no_depth) +
                                   " without depth skipped"
                             : std::string())
                << "), " << voxels.size() << " voxels so far" << std::endl;
    }
    RequireInput(voxels.size() > 0, model_path,
                 "no depth point of any registered frame");
    const size_t hash_mb = voxels.bytes() >> 20;
    const size_t num_dropped = voxels.num_out_of_range();
    PointCloud cloud = voxels.TakeCloud();
    const size_t num_fused = cloud.size();

    if (free_space) {
      // Second pass over the same depth maps: every fused point against
      // every view of both sides.
      FreeSpaceFilter filter(cloud.positions, fs_options);
      const int stride = frame_stride * free_space_stride;
      for (const MergedSide& s : sides) {
        for (size_t k = 0; k < s.frames.size(); k += stride) {
          const cv::Mat depth = s.Depth(k);
          if (depth.empty()) continue;
          filter.AddView(rays, s.cam_from_worlds[k], depth);
        }
      }
      const std::vector<bool> keep = filter.Keep();
      PointCloud kept;
      for (size_t i = 0; i < keep.size(); ++i) {
        if (!keep[i]) continue;
        kept.positions.push_back(cloud.positions[i]);
        kept.colors.push_back(cloud.colors[i]);
        kept.sides.push_back(cloud.sides[i]);
      }
      std::cout << "fuse_cloud: free-space filter: " << filter.num_views()
                << " views, " << (num_fused - kept.size()) << " of "
                << num_fused << " points seen through and removed"
                << std::endl;
      cloud = std::move(kept);
    }
    WritePointCloudPly(output, cloud);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
            .count();
    std::cout << "fuse_cloud: " << points_in << " depth points in, "
              << cloud.size() << " points out (voxel " << voxel_m << " m, "
              << hash_mb << " MB voxel table"
              << (num_dropped ? ", " + std::to_string(num_dropped) +
                                    " points beyond +-32767 voxels of the "
                                    "first dropped"
                              : std::string())
              << "), " << seconds << " s; wrote " << output << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("fuse_cloud",
                           "merged dense cloud: every registered frame's depth "
                           "with its merged pose, voxel-averaged, free-space "
                           "filtered -> PLY",
                           RunFuseCloud);

}  // namespace treemorph::cli
