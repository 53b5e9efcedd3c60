#include "semantic/tsdf.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <thread>
#include <unordered_set>

#include "colmap_ext/error.h"
#include "colmap_ext/parallel.h"

namespace treemorph {
namespace {

constexpr int kB = kTsdfBlockSize;
constexpr int kBlockVoxels = kB * kB * kB;
constexpr int64_t kKeyOffset = int64_t{1} << 20;
constexpr int64_t kKeyMask = (int64_t{1} << 21) - 1;

inline int FloorDiv(int a, int b) {
  return a >= 0 ? a / b : -((-a + b - 1) / b);
}

bool IsPinholeModel(CameraModelId model) {
  return model == CameraModelId::kPinhole ||
         model == CameraModelId::kSimplePinhole;
}

}  // namespace

void TsdfOptions::Check() const {
  RequireOption(std::isfinite(voxel_size_m) && voxel_size_m > 0, "TsdfOptions",
                "voxel_size_m", "must be positive");
  RequireOption(std::isfinite(truncation_voxels) && truncation_voxels >= 1,
                "TsdfOptions", "truncation_voxels", "must be >= 1");
  RequireOption(std::isfinite(min_depth_m) && min_depth_m > 0, "TsdfOptions",
                "min_depth_m", "must be positive");
  RequireOption(std::isfinite(max_depth_m) && max_depth_m > min_depth_m,
                "TsdfOptions", "max_depth_m",
                "must be greater than min_depth_m");
  RequireOption(std::isfinite(max_weight) && max_weight >= 1, "TsdfOptions",
                "max_weight", "must be >= 1");
  RequireOption(std::isfinite(carving_weight) && carving_weight >= 0 &&
                    carving_weight <= 1,
                "TsdfOptions", "carving_weight", "must be in [0, 1]");
  RequireOption(num_threads >= 1, "TsdfOptions", "num_threads", "must be >= 1");
}

CameraRays::CameraRays(const CameraIntrinsics& camera)
    : camera_(camera), is_pinhole_(IsPinholeModel(camera.model)) {
  if (camera.width <= 0 || camera.height <= 0) {
    throw std::invalid_argument("CameraRays: camera size must be positive");
  }
  fx_ = camera.FocalX();
  fy_ = camera.FocalY();
  cx_ = camera.PrincipalX();
  cy_ = camera.PrincipalY();
  rays_.resize(static_cast<size_t>(camera.width) * camera.height);
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      Eigen::Vector2d r;
      if (is_pinhole_) {
        r = Eigen::Vector2d((u - cx_) / fx_, (v - cy_) / fy_);
      } else {
        r = camera.CameraFromImage(Eigen::Vector2d(u, v));
      }
      rays_[static_cast<size_t>(v) * camera.width + u] = r.cast<float>();
    }
  }
}

bool CameraRays::Project(const Eigen::Vector3d& x_cam,
                         Eigen::Vector2d* uv) const {
  if (x_cam.z() <= 0) return false;
  if (is_pinhole_) {
    (*uv) << fx_ * x_cam.x() / x_cam.z() + cx_,
        fy_ * x_cam.y() / x_cam.z() + cy_;
    return true;
  }
  return camera_.ImageFromCamera(x_cam, uv);
}

TsdfVolume::TsdfVolume(const TsdfOptions& options) : options_(options) {
  options_.Check();
}

TsdfVolume::BlockKey TsdfVolume::Key(int bx, int by, int bz) {
  return ((bx + kKeyOffset) & kKeyMask) << 42 |
         ((by + kKeyOffset) & kKeyMask) << 21 | ((bz + kKeyOffset) & kKeyMask);
}

Eigen::Vector3i TsdfVolume::KeyToIndex(BlockKey key) {
  return Eigen::Vector3i(
      static_cast<int>(((key >> 42) & kKeyMask) - kKeyOffset),
      static_cast<int>(((key >> 21) & kKeyMask) - kKeyOffset),
      static_cast<int>((key & kKeyMask) - kKeyOffset));
}

const TsdfVolume::Block* TsdfVolume::FindBlock(BlockKey key) const {
  const auto it = blocks_.find(key);
  return it == blocks_.end() ? nullptr : it->second.get();
}

bool TsdfVolume::Voxel(const Eigen::Vector3i& index, float* tsdf,
                       const Block** cache, BlockKey* cache_key) const {
  const int bx = FloorDiv(index.x(), kB);
  const int by = FloorDiv(index.y(), kB);
  const int bz = FloorDiv(index.z(), kB);
  const BlockKey key = Key(bx, by, bz);
  if (key != *cache_key) {
    *cache = FindBlock(key);
    *cache_key = key;
  }
  if (*cache == nullptr) return false;
  const int lx = index.x() - bx * kB;
  const int ly = index.y() - by * kB;
  const int lz = index.z() - bz * kB;
  const int i = (lz * kB + ly) * kB + lx;
  if ((*cache)->weight[i] <= 0) return false;
  *tsdf = (*cache)->tsdf[i];
  return true;
}

void TsdfVolume::CheckDepth(const cv::Mat& depth_m,
                            const CameraRays& rays) const {
  if (depth_m.type() != CV_32F || depth_m.cols != rays.width() ||
      depth_m.rows != rays.height()) {
    throw std::invalid_argument(
        "TsdfVolume: depth map must be CV_32F of the camera's size " +
        std::to_string(rays.width()) + "x" + std::to_string(rays.height()));
  }
}

void TsdfVolume::Allocate(const cv::Mat& depth_m, const CameraRays& rays,
                          const Rigid3d& world_from_camera) {
  CheckDepth(depth_m, rays);
  const Eigen::Matrix3f R = world_from_camera.RotationMatrix().cast<float>();
  const Eigen::Vector3f t = world_from_camera.translation.cast<float>();
  const float trunc = static_cast<float>(options_.truncation_m());
  const float block_len = static_cast<float>(options_.voxel_size_m * kB);
  const float inv_block = 1.0f / block_len;
  const float min_d = static_cast<float>(options_.min_depth_m);
  const float max_d = static_cast<float>(options_.max_depth_m);
  const int width = rays.width();
  const int height = rays.height();
  // Pixels are sampled every `stride` pixels: a block is 8 voxels wide,
  // far more than the footprint of two pixels at the working depths.
  const int stride = 2;
  const int num_threads = options_.num_threads;
  std::vector<std::unordered_set<BlockKey>> keys(num_threads);
  ParallelFor(height, num_threads, [&](int thread, int v_begin, int v_end) {
    auto& local = keys[thread];
    BlockKey last = -1;
    for (int v = v_begin; v < v_end; ++v) {
      if (v % stride != 0 && v != height - 1) continue;
      const float* row = depth_m.ptr<float>(v);
      for (int u = 0; u < width; u += (u + stride < width || u == width - 1)
                                          ? stride
                                          : width - 1 - u) {
        const float d = row[u];
        if (!(d >= min_d && d <= max_d)) {
          if (u == width - 1) break;
          continue;
        }
        const Eigen::Vector2f& r = rays.ray(u, v);
        const Eigen::Vector3f dir(r.x(), r.y(), 1.0f);
        const float len = dir.norm();
        // Band [d - trunc, d + trunc] along the ray, in z units.
        const float dz = trunc / len;
        const int num_samples = std::max(
            2, static_cast<int>(std::ceil(2 * trunc / (0.5f * block_len))) + 1);
        for (int s = 0; s < num_samples; ++s) {
          const float z = d - dz + 2 * dz * s / (num_samples - 1);
          if (z <= 0) continue;
          const Eigen::Vector3f x = R * (z * dir) + t;
          const BlockKey key =
              Key(static_cast<int>(std::floor(x.x() * inv_block)),
                  static_cast<int>(std::floor(x.y() * inv_block)),
                  static_cast<int>(std::floor(x.z() * inv_block)));
          if (key != last) {
            local.insert(key);
            last = key;
          }
        }
        if (u == width - 1) break;
      }
    }
  });
  for (const auto& local : keys) {
    for (const BlockKey key : local) {
      auto& block = blocks_[key];
      if (!block) {
        block = std::make_unique<Block>();
        std::fill(block->tsdf, block->tsdf + kBlockVoxels, 1.0f);
        std::fill(block->weight, block->weight + kBlockVoxels, 0.0f);
      }
    }
  }
}

void TsdfVolume::Update(const cv::Mat& depth_m, const CameraRays& rays,
                        const Rigid3d& world_from_camera) {
  CheckDepth(depth_m, rays);
  const Rigid3d cam_from_world = world_from_camera.Inverse();
  const Eigen::Matrix3d R = cam_from_world.RotationMatrix();
  const Eigen::Vector3d t = cam_from_world.translation;
  const double vs = options_.voxel_size_m;
  const double trunc = options_.truncation_m();
  const double block_len = vs * kB;
  const double half_diag = 0.5 * std::sqrt(3.0) * block_len;
  const double min_d = options_.min_depth_m;
  const double max_d = options_.max_depth_m;
  const float max_w = static_cast<float>(options_.max_weight);
  const float carve_w = static_cast<float>(options_.carving_weight);
  const int width = rays.width();
  const int height = rays.height();
  const double f_max = std::max(rays.camera().FocalX(), rays.camera().FocalY());

  std::vector<Block*> block_ptrs;
  std::vector<BlockKey> block_keys;
  block_ptrs.reserve(blocks_.size());
  block_keys.reserve(blocks_.size());
  for (auto& [key, block] : blocks_) {
    block_ptrs.push_back(block.get());
    block_keys.push_back(key);
  }
  ParallelFor(
      static_cast<int>(block_ptrs.size()), options_.num_threads,
      [&](int, int b_begin, int b_end) {
        for (int b = b_begin; b < b_end; ++b) {
          const Eigen::Vector3i bi = KeyToIndex(block_keys[b]);
          const Eigen::Vector3d origin = bi.cast<double>() * block_len;
          const Eigen::Vector3d centre_cam =
              R * (origin + Eigen::Vector3d::Constant(0.5 * block_len)) + t;
          // Frustum culling of the whole block.
          if (centre_cam.z() + half_diag < min_d ||
              centre_cam.z() - half_diag > max_d + trunc) {
            continue;
          }
          if (centre_cam.z() > half_diag) {
            Eigen::Vector2d c_uv;
            if (rays.Project(centre_cam, &c_uv)) {
              const double margin =
                  f_max * half_diag / (centre_cam.z() - half_diag) + 2;
              if (c_uv.x() < -margin || c_uv.y() < -margin ||
                  c_uv.x() > width - 1 + margin ||
                  c_uv.y() > height - 1 + margin) {
                continue;
              }
            }
          }
          Block* block = block_ptrs[b];
          for (int lz = 0; lz < kB; ++lz) {
            for (int ly = 0; ly < kB; ++ly) {
              for (int lx = 0; lx < kB; ++lx) {
                const Eigen::Vector3d x_world =
                    origin + Eigen::Vector3d((lx + 0.5) * vs, (ly + 0.5) * vs,
                                             (lz + 0.5) * vs);
                const Eigen::Vector3d x_cam = R * x_world + t;
                if (x_cam.z() <= 0) continue;
                Eigen::Vector2d uv;
                if (!rays.Project(x_cam, &uv)) continue;
                const int u = static_cast<int>(std::lround(uv.x()));
                const int v = static_cast<int>(std::lround(uv.y()));
                if (u < 0 || v < 0 || u >= width || v >= height) continue;
                const float d = depth_m.at<float>(v, u);
                if (!(d >= min_d && d <= max_d)) continue;
                const double sdf = d - x_cam.z();
                if (sdf < -trunc) continue;
                const int i = (lz * kB + ly) * kB + lx;
                float value;
                float w;
                if (sdf > trunc) {
                  if (carve_w <= 0) continue;
                  value = 1.0f;
                  w = carve_w;
                } else {
                  value = static_cast<float>(sdf / trunc);
                  w = 1.0f;
                }
                float& wv = block->weight[i];
                float& tv = block->tsdf[i];
                tv = (tv * wv + value * w) / (wv + w);
                wv = std::min(wv + w, max_w);
              }
            }
          }
        }
      });
}

void TsdfVolume::Integrate(const cv::Mat& depth_m, const CameraRays& rays,
                           const Rigid3d& world_from_camera) {
  Allocate(depth_m, rays, world_from_camera);
  Update(depth_m, rays, world_from_camera);
}

void TsdfVolume::IntegrateFrames(const std::vector<TsdfFrame>& frames,
                                 const CameraRays& rays) {
  for (const TsdfFrame& frame : frames) {
    Allocate(*frame.depth_m, rays, frame.world_from_camera);
  }
  for (const TsdfFrame& frame : frames) {
    Update(*frame.depth_m, rays, frame.world_from_camera);
  }
}

bool TsdfVolume::Interpolate(const Eigen::Vector3d& x_world,
                             float* tsdf) const {
  const Block* cache = nullptr;
  BlockKey cache_key = -1;
  return InterpolateCached(x_world, tsdf, &cache, &cache_key);
}

bool TsdfVolume::InterpolateCached(const Eigen::Vector3d& x_world, float* tsdf,
                                   const Block** cache,
                                   BlockKey* cache_key) const {
  const Eigen::Vector3d g =
      x_world / options_.voxel_size_m - Eigen::Vector3d::Constant(0.5);
  const Eigen::Vector3d g0 = g.array().floor();
  const Eigen::Vector3i i0 = g0.cast<int>();
  const Eigen::Vector3d f = g - g0;
  // Trilinear weights renormalised over the observed voxels (at the edge
  // of the observed region, e.g. the border of every frustum, some of the
  // eight are unobserved); at least a quarter of the weight must be
  // observed.
  double sum = 0, weight = 0;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3i d((c & 1), (c >> 1) & 1, (c >> 2) & 1);
    float value;
    if (!Voxel(i0 + d, &value, cache, cache_key)) continue;
    const double w = (d.x() ? f.x() : 1 - f.x()) * (d.y() ? f.y() : 1 - f.y()) *
                     (d.z() ? f.z() : 1 - f.z());
    sum += w * value;
    weight += w;
  }
  if (weight < 0.25) return false;
  *tsdf = static_cast<float>(sum / weight);
  return true;
}

cv::Mat TsdfVolume::RayCast(const CameraRays& rays,
                            const Rigid3d& world_from_camera) const {
  const int width = rays.width();
  const int height = rays.height();
  cv::Mat out(height, width, CV_32F, cv::Scalar(0));
  const Eigen::Matrix3d R = world_from_camera.RotationMatrix();
  const Eigen::Vector3d centre = world_from_camera.translation;
  const double vs = options_.voxel_size_m;
  const double trunc = options_.truncation_m();
  const double block_len = vs * kB;
  const double inv_block = 1.0 / block_len;
  const double min_d = options_.min_depth_m;
  const double max_d = options_.max_depth_m;
  ParallelFor(height, options_.num_threads, [&](int, int v_begin, int v_end) {
    for (int v = v_begin; v < v_end; ++v) {
      float* row = out.ptr<float>(v);
      for (int u = 0; u < width; ++u) {
        const Eigen::Vector2f& r = rays.ray(u, v);
        const Eigen::Vector3d dir_cam(r.x(), r.y(), 1.0);
        const double len = dir_cam.norm();  // metres per unit of z
        const Eigen::Vector3d dir = R * dir_cam;
        const Block* cache = nullptr;
        BlockKey cache_key = -1;
        double z = min_d;
        bool have_prev = false;
        double z_prev = 0;
        float f_prev = 0;
        while (z <= max_d) {
          const Eigen::Vector3d x = centre + z * dir;
          const BlockKey key =
              Key(static_cast<int>(std::floor(x.x() * inv_block)),
                  static_cast<int>(std::floor(x.y() * inv_block)),
                  static_cast<int>(std::floor(x.z() * inv_block)));
          if (key != cache_key) {
            cache = FindBlock(key);
            cache_key = key;
          }
          if (cache == nullptr) {
            // Unallocated block: jump to where the ray leaves it.
            have_prev = false;
            double exit = std::numeric_limits<double>::infinity();
            for (int a = 0; a < 3; ++a) {
              if (std::abs(dir[a]) < 1e-12) continue;
              const double b = std::floor(x[a] * inv_block) * block_len;
              const double bound = dir[a] > 0 ? b + block_len : b;
              exit = std::min(exit, (bound - x[a]) / dir[a]);
            }
            z += std::max(exit, 0.0) + 1e-3 * vs / len;
            continue;
          }
          float f;
          if (!InterpolateCached(x, &f, &cache, &cache_key)) {
            have_prev = false;
            z += vs / len;
            continue;
          }
          if (have_prev && f_prev > 0 && f <= 0) {
            const double z_hit = z_prev + (z - z_prev) * f_prev / (f_prev - f);
            row[u] = static_cast<float>(z_hit);
            break;
          }
          have_prev = true;
          z_prev = z;
          f_prev = f;
          // Step by the distance the TSDF guarantees, at least half a voxel
          // and at most the truncation distance.
          const double step =
              std::clamp(0.8 * static_cast<double>(f) * trunc, 0.5 * vs, trunc);
          z += step / len;
        }
      }
    }
  });
  return out;
}

size_t TsdfVolume::num_observed_voxels() const {
  size_t n = 0;
  for (const auto& [key, block] : blocks_) {
    for (int i = 0; i < kBlockVoxels; ++i) n += block->weight[i] > 0;
  }
  return n;
}

}  // namespace treemorph
