#include "semantic/depth_refinement.h"

#include <algorithm>
#include <functional>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>

#include "colmap_ext/error.h"
#include "colmap_ext/parallel.h"

namespace treemorph {
namespace {

double Seconds(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
      .count();
}

}  // namespace

double DepthNoiseModel::SigmaZ(double z_m) const {
  if (stereo_baseline_m && *stereo_baseline_m > 0 && focal_px > 0) {
    return z_m * z_m * sigma_disparity_px / (focal_px * *stereo_baseline_m);
  }
  return relative_sigma * z_m;
}

DepthNoiseModel DepthNoiseModel::FromRig(const Rig& rig,
                                         double sigma_disparity_px,
                                         double relative_sigma) {
  DepthNoiseModel model;
  model.stereo_baseline_m = rig.stereo_baseline_m;
  const CameraIntrinsics& stereo = rig.has_ir ? rig.ir : rig.color;
  model.focal_px = 0.5 * (stereo.FocalX() + stereo.FocalY());
  model.sigma_disparity_px = sigma_disparity_px;
  model.relative_sigma = relative_sigma;
  return model;
}

void DepthRefinementOptions::Check() const {
  tsdf.Check();
  RequireOption(num_fused_frames >= 1, "DepthRefinementOptions",
                "num_fused_frames", "must be >= 1");
  RequireOption(
      std::isfinite(angle_weight_m_per_rad) && angle_weight_m_per_rad >= 0,
      "DepthRefinementOptions", "angle_weight_m_per_rad", "must be >= 0");
  RequireOption(std::isfinite(consistency_sigmas) && consistency_sigmas > 0,
                "DepthRefinementOptions", "consistency_sigmas",
                "must be positive");
  RequireOption(std::isfinite(min_consistency_threshold_m) &&
                    min_consistency_threshold_m >= 0,
                "DepthRefinementOptions", "min_consistency_threshold_m",
                "must be >= 0");
  RequireOption(std::isfinite(floating_radius_m) && floating_radius_m > 0,
                "DepthRefinementOptions", "floating_radius_m",
                "must be positive");
  RequireOption(floating_min_neighbors >= 0, "DepthRefinementOptions",
                "floating_min_neighbors", "must be >= 0");
  RequireOption(
      std::isfinite(floating_noise_sigmas) && floating_noise_sigmas >= 0,
      "DepthRefinementOptions", "floating_noise_sigmas", "must be >= 0");
  RequireOption(std::isfinite(floating_pixel_footprints) &&
                    floating_pixel_footprints >= 0,
                "DepthRefinementOptions", "floating_pixel_footprints",
                "must be >= 0");
}

DepthRefinementReport& DepthRefinementReport::operator+=(
    const DepthRefinementReport& o) {
  num_valid_input += o.num_valid_input;
  num_unchecked_range += o.num_unchecked_range;
  num_removed_inconsistent += o.num_removed_inconsistent;
  num_removed_no_surface += o.num_removed_no_surface;
  num_removed_floating += o.num_removed_floating;
  num_valid_output += o.num_valid_output;
  num_fused_frames += o.num_fused_frames;
  fusion_seconds += o.fusion_seconds;
  filter_seconds += o.filter_seconds;
  return *this;
}

std::vector<size_t> SelectFusionFrames(
    const std::vector<Rigid3d>& world_from_cameras, size_t target, int k,
    double angle_weight_m_per_rad) {
  if (target >= world_from_cameras.size()) {
    throw std::invalid_argument("SelectFusionFrames: target out of range");
  }
  if (k < 1) throw std::invalid_argument("SelectFusionFrames: k must be >= 1");
  const Rigid3d& t = world_from_cameras[target];
  const Eigen::Vector3d z_t = t.RotationMatrix().col(2);
  std::vector<std::pair<double, size_t>> dist;
  dist.reserve(world_from_cameras.size());
  for (size_t i = 0; i < world_from_cameras.size(); ++i) {
    const Rigid3d& p = world_from_cameras[i];
    const Eigen::Vector3d z_i = p.RotationMatrix().col(2);
    const double angle = std::atan2(z_t.cross(z_i).norm(), z_t.dot(z_i));
    const double d = i == target ? -1.0
                                 : (p.translation - t.translation).norm() +
                                       angle_weight_m_per_rad * angle;
    dist.emplace_back(d, i);
  }
  const size_t n = std::min<size_t>(k, dist.size());
  std::partial_sort(dist.begin(), dist.begin() + n, dist.end());
  std::vector<size_t> out;
  for (size_t i = 0; i < n; ++i) out.push_back(dist[i].second);
  return out;
}

FloatingRadius FloatingRadiusOf(const DepthNoiseModel& noise,
                                const DepthRefinementOptions& options) {
  const double r0 = options.floating_radius_m;
  const double k_sigma = options.floating_noise_sigmas;
  const double k_pixel = options.floating_pixel_footprints;
  return [noise, r0, k_sigma, k_pixel](float z, float pixel_m) {
    return static_cast<float>(std::max({r0, k_sigma * noise.SigmaZ(z),
                                        k_pixel * static_cast<double>(pixel_m)}));
  };
}

double ConsistencyThreshold(double z_m, const DepthNoiseModel& noise,
                            const DepthRefinementOptions& options) {
  return std::max(options.min_consistency_threshold_m,
                  options.consistency_sigmas * noise.SigmaZ(z_m));
}

cv::Mat RemoveInconsistentPixels(const cv::Mat& raw, const cv::Mat& fused,
                                 const DepthNoiseModel& noise,
                                 const DepthRefinementOptions& options,
                                 DepthRefinementReport* report) {
  if (raw.type() != CV_32F || fused.type() != CV_32F ||
      raw.size() != fused.size()) {
    throw std::invalid_argument(
        "RemoveInconsistentPixels: raw and fused must be CV_32F of one size");
  }
  cv::Mat out = raw.clone();
  DepthRefinementReport local;
  for (int v = 0; v < raw.rows; ++v) {
    const float* r = raw.ptr<float>(v);
    const float* f = fused.ptr<float>(v);
    float* o = out.ptr<float>(v);
    for (int u = 0; u < raw.cols; ++u) {
      const float z = r[u];
      if (!(z > 0) || !std::isfinite(z)) {
        o[u] = 0;
        continue;
      }
      ++local.num_valid_input;
      if (z < options.tsdf.min_depth_m || z > options.tsdf.max_depth_m) {
        ++local.num_unchecked_range;
        continue;
      }
      if (!(f[u] > 0)) {
        if (options.drop_pixels_without_fused_surface) {
          ++local.num_removed_no_surface;
          o[u] = 0;
        }
        continue;
      }
      if (std::abs(z - f[u]) > ConsistencyThreshold(z, noise, options)) {
        ++local.num_removed_inconsistent;
        o[u] = 0;
      }
    }
  }
  if (report != nullptr) {
    report->num_valid_input = local.num_valid_input;
    report->num_unchecked_range = local.num_unchecked_range;
    report->num_removed_inconsistent = local.num_removed_inconsistent;
    report->num_removed_no_surface = local.num_removed_no_surface;
  }
  return out;
}

size_t RemoveFloatingPixels(const CameraRays& rays, double radius_m,
                            int min_neighbors, cv::Mat* depth_m,
                            int num_threads) {
  if (!(radius_m > 0)) {
    throw std::invalid_argument("RemoveFloatingPixels: radius_m must be > 0");
  }
  const float r = static_cast<float>(radius_m);
  return RemoveFloatingPixels(
      rays, [r](float, float) { return r; }, min_neighbors, depth_m,
      num_threads);
}

size_t RemoveFloatingPixels(const CameraRays& rays,
                            const FloatingRadius& radius_of, int min_neighbors,
                            cv::Mat* depth_m, int num_threads) {
  if (depth_m == nullptr || depth_m->type() != CV_32F ||
      depth_m->cols != rays.width() || depth_m->rows != rays.height()) {
    throw std::invalid_argument(
        "RemoveFloatingPixels: depth must be CV_32F of the camera's size");
  }
  if (min_neighbors <= 0) return 0;
  // The 3D neighbours of a pixel's point on any surface seen by this camera
  // project next to it, so the search runs over an image window whose
  // half-size covers the radius at the pixel's depth (one pixel spans
  // z * |ray(u+1, v) - ray(u, v)| metres), capped at kMaxHalfWindow pixels.
  constexpr int kMaxHalfWindow = 5;
  const int w = depth_m->cols, h = depth_m->rows;
  const cv::Mat in = depth_m->clone();
  std::vector<char> floating(static_cast<size_t>(w) * h, 0);
  ParallelFor(h, num_threads, [&](int, int v_begin, int v_end) {
    for (int v = v_begin; v < v_end; ++v) {
      for (int u = 0; u < w; ++u) {
        const float z = in.at<float>(v, u);
        if (!(z > 0) || !std::isfinite(z)) continue;
        const Eigen::Vector2f& ray = rays.ray(u, v);
        const Eigen::Vector3f x(ray.x() * z, ray.y() * z, z);
        const int un = u + 1 < w ? u + 1 : u - 1;
        const float pixel_m = z * (rays.ray(un, v) - ray).norm();
        const float radius = radius_of(z, pixel_m);
        const float r2 = radius * radius;
        const int half = std::clamp(
            static_cast<int>(std::ceil(radius / std::max(pixel_m, 1e-9f))), 1,
            kMaxHalfWindow);
        int count = 0;
        for (int dv = -half; dv <= half && count < min_neighbors; ++dv) {
          const int vv = v + dv;
          if (vv < 0 || vv >= h) continue;
          const float* row = in.ptr<float>(vv);
          for (int du = -half; du <= half && count < min_neighbors; ++du) {
            const int uu = u + du;
            if (uu < 0 || uu >= w || (du == 0 && dv == 0)) continue;
            const float zn = row[uu];
            if (!(zn > 0)) continue;
            const Eigen::Vector2f& rn = rays.ray(uu, vv);
            const Eigen::Vector3f xn(rn.x() * zn, rn.y() * zn, zn);
            if ((xn - x).squaredNorm() <= r2) ++count;
          }
        }
        floating[static_cast<size_t>(v) * w + u] = count < min_neighbors;
      }
    }
  });
  size_t removed = 0;
  float* data = depth_m->ptr<float>();
  for (size_t i = 0; i < floating.size(); ++i) {
    if (floating[i]) {
      data[i] = 0;
      ++removed;
    }
  }
  return removed;
}

DepthSequenceRefiner::DepthSequenceRefiner(
    const CameraIntrinsics& color, const DepthNoiseModel& noise,
    const DepthRefinementOptions& options,
    std::vector<Rigid3d> world_from_cameras, DepthLoader load_depth)
    : rays_(color),
      noise_(noise),
      options_(options),
      world_from_cameras_(std::move(world_from_cameras)),
      load_depth_(std::move(load_depth)) {
  options_.Check();
}

const cv::Mat& DepthSequenceRefiner::Depth(size_t index) {
  auto it = cache_.find(index);
  if (it != cache_.end()) return it->second;
  cv::Mat depth = load_depth_(index);
  if (depth.type() != CV_32F || depth.cols != rays_.width() ||
      depth.rows != rays_.height()) {
    throw std::invalid_argument("DepthSequenceRefiner: depth of frame " +
                                std::to_string(index) +
                                " is not CV_32F of the colour camera's size");
  }
  return cache_.emplace(index, std::move(depth)).first->second;
}

cv::Mat DepthSequenceRefiner::FusedDepth(size_t index, int* num_fused) {
  const std::vector<size_t> selected =
      SelectFusionFrames(world_from_cameras_, index, options_.num_fused_frames,
                         options_.angle_weight_m_per_rad);
  // Keep the cache to the frames in use (plus this window's frames).
  const size_t max_cache = 2 * static_cast<size_t>(options_.num_fused_frames);
  if (cache_.size() > max_cache) {
    for (auto it = cache_.begin(); it != cache_.end();) {
      if (std::find(selected.begin(), selected.end(), it->first) ==
          selected.end()) {
        it = cache_.erase(it);
      } else {
        ++it;
      }
    }
  }
  std::vector<TsdfFrame> frames;
  for (const size_t i : selected) {
    frames.push_back({&Depth(i), world_from_cameras_[i]});
  }
  TsdfVolume volume(options_.tsdf);
  volume.IntegrateFrames(frames, rays_);
  if (num_fused != nullptr) *num_fused = static_cast<int>(frames.size());
  return volume.RayCast(rays_, world_from_cameras_[index]);
}

cv::Mat DepthSequenceRefiner::RefineFrame(size_t index,
                                          DepthRefinementReport* report) {
  if (index >= world_from_cameras_.size()) {
    throw std::invalid_argument("DepthSequenceRefiner: frame out of range");
  }
  DepthRefinementReport local;
  auto start = std::chrono::steady_clock::now();
  const cv::Mat fused = FusedDepth(index, &local.num_fused_frames);
  local.fusion_seconds = Seconds(start);
  start = std::chrono::steady_clock::now();
  cv::Mat refined =
      RemoveInconsistentPixels(Depth(index), fused, noise_, options_, &local);
  local.num_removed_floating = RemoveFloatingPixels(
      rays_, FloatingRadiusOf(noise_, options_),
      options_.floating_min_neighbors, &refined, options_.tsdf.num_threads);
  local.num_valid_output = static_cast<size_t>(cv::countNonZero(refined > 0));
  local.filter_seconds = Seconds(start);
  if (report != nullptr) *report = local;
  return refined;
}

}  // namespace treemorph
