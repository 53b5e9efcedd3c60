#include "semantic/free_space_filter.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <numeric>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <string>

#include "colmap_ext/error.h"
#include "colmap_ext/parallel.h"

namespace treemorph {

void FreeSpaceFilterOptions::Check() const {
  RequireOption(std::isfinite(margin_m) && margin_m > 0,
                "FreeSpaceFilterOptions", "margin_m", "must be positive");
  RequireOption(std::isfinite(margin_per_m) && margin_per_m >= 0,
                "FreeSpaceFilterOptions", "margin_per_m", "must be >= 0");
  RequireOption(window_radius_px >= 0 && window_radius_px <= 10,
                "FreeSpaceFilterOptions", "window_radius_px",
                "must be in [0, 10]");
  RequireOption(min_violations >= 1, "FreeSpaceFilterOptions", "min_violations",
                "must be >= 1");
  RequireOption(std::isfinite(max_violation_ratio) && max_violation_ratio >= 0,
                "FreeSpaceFilterOptions", "max_violation_ratio",
                "must be >= 0");
  RequireOption(std::isfinite(min_depth_m) && min_depth_m >= 0,
                "FreeSpaceFilterOptions", "min_depth_m", "must be >= 0");
  RequireOption(std::isfinite(max_depth_m) && max_depth_m > min_depth_m,
                "FreeSpaceFilterOptions", "max_depth_m",
                "must be > min_depth_m");
  RequireOption(num_threads >= 1, "FreeSpaceFilterOptions", "num_threads",
                "must be >= 1");
}

FreeSpaceFilter::FreeSpaceFilter(const std::vector<Eigen::Vector3d>& pts,
                                 const FreeSpaceFilterOptions& options)
    : options_(options) {
  options_.Check();
  if (pts.size() > std::numeric_limits<uint32_t>::max()) {
    throw std::invalid_argument("FreeSpaceFilter: more than 2^32 points");
  }
  violations_.assign(pts.size(), 0);
  support_.assign(pts.size(), 0);
  if (pts.empty()) return;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : pts) mean += p;
  mean /= static_cast<double>(pts.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& p : pts) cov += (p - mean) * (p - mean).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  axis_ = eig.eigenvectors().col(2);
  order_.resize(pts.size());
  std::iota(order_.begin(), order_.end(), 0u);
  std::vector<double> key(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) key[i] = axis_.dot(pts[i]);
  std::sort(order_.begin(), order_.end(),
            [&](uint32_t a, uint32_t b) { return key[a] < key[b]; });
  keys_.resize(pts.size());
  sorted_.resize(pts.size());
  for (size_t i = 0; i < order_.size(); ++i) {
    keys_[i] = key[order_[i]];
    sorted_[i] = pts[order_[i]].cast<float>();
  }
}

void FreeSpaceFilter::AddView(const CameraRays& rays,
                              const Rigid3d& cam_from_world,
                              const cv::Mat& depth_m) {
  if (depth_m.type() != CV_32F || depth_m.cols != rays.width() ||
      depth_m.rows != rays.height()) {
    throw std::invalid_argument(
        "FreeSpaceFilter::AddView: depth must be CV_32F of the camera's size");
  }
  // Pixels without a measurement (or out of range) are unknown: +inf in the
  // window minimum, so the minimum is over the measured pixels only, and a
  // window without any measurement is no evidence either way.
  constexpr float kUnknown = std::numeric_limits<float>::infinity();
  cv::Mat measured = depth_m.clone();
  for (int v = 0; v < measured.rows; ++v) {
    float* row = measured.ptr<float>(v);
    for (int u = 0; u < measured.cols; ++u) {
      const float z = row[u];
      if (!(z >= options_.min_depth_m && z <= options_.max_depth_m))
        row[u] = kUnknown;
    }
  }
  cv::Mat window_min;
  const int k = 2 * options_.window_radius_px + 1;
  cv::erode(measured, window_min,
            cv::getStructuringElement(cv::MORPH_RECT, cv::Size(k, k)),
            cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(kUnknown));
  const Eigen::Matrix3d r = cam_from_world.RotationMatrix();
  const Eigen::Vector3d t = cam_from_world.translation;
  // The frustum up to max_depth_m (camera centre and the image corners'
  // rays at that depth) on the principal axis: the points to visit.
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  double lo = axis_.dot(world_from_cam.translation), hi = lo;
  const double zmax = options_.max_depth_m;
  for (const auto& [cu, cv] : {std::pair<int, int>{0, 0},
                               {rays.width() - 1, 0},
                               {0, rays.height() - 1},
                               {rays.width() - 1, rays.height() - 1}}) {
    const Eigen::Vector2f& ray = rays.ray(cu, cv);
    const double k = axis_.dot(world_from_cam *
                               Eigen::Vector3d(zmax * ray.x(), zmax * ray.y(), zmax));
    lo = std::min(lo, k);
    hi = std::max(hi, k);
  }
  // Rays of a distorted camera may bulge beyond the corners' span.
  const double pad = 0.05 * (hi - lo);
  const size_t first = static_cast<size_t>(
      std::lower_bound(keys_.begin(), keys_.end(), lo - pad) - keys_.begin());
  const size_t last = static_cast<size_t>(
      std::upper_bound(keys_.begin(), keys_.end(), hi + pad) - keys_.begin());
  if (first >= last) {
    ++num_views_;
    return;
  }
  ParallelFor(
      static_cast<int>(last - first), options_.num_threads,
      [&](int, int begin, int end) {
        for (int j = begin; j < end; ++j) {
          const size_t i = first + j;
          const Eigen::Vector3d x = r * sorted_[i].cast<double>() + t;
          if (!(x.z() > options_.min_depth_m)) continue;
          Eigen::Vector2d uv;
          if (!rays.Project(x, &uv)) continue;
          // OpenCV convention: pixel (u, v) covers [u - 0.5, u + 0.5).
          const int u = static_cast<int>(std::lround(uv.x()));
          const int v = static_cast<int>(std::lround(uv.y()));
          if (u < 0 || v < 0 || u >= measured.cols || v >= measured.rows)
            continue;
          const double margin =
              options_.margin_m + options_.margin_per_m * x.z();
          const float centre = measured.at<float>(v, u);
          const float nearest = window_min.at<float>(v, u);
          if (std::isfinite(centre) && std::abs(centre - x.z()) <= margin) {
            if (support_[i] < 65535) ++support_[i];
          } else if (std::isfinite(nearest) && nearest > x.z() + margin) {
            if (violations_[i] < 65535) ++violations_[i];
          }
        }
      });
  ++num_views_;
}

std::vector<bool> FreeSpaceFilter::Keep() const {
  std::vector<bool> keep(order_.size(), true);
  for (size_t i = 0; i < order_.size(); ++i) {
    const int v = violations_[i];
    keep[order_[i]] = !(v >= options_.min_violations &&
                        v > options_.max_violation_ratio * support_[i]);
  }
  return keep;
}

std::vector<uint16_t> FreeSpaceFilter::violations() const {
  std::vector<uint16_t> out(order_.size());
  for (size_t i = 0; i < order_.size(); ++i) out[order_[i]] = violations_[i];
  return out;
}

std::vector<uint16_t> FreeSpaceFilter::support() const {
  std::vector<uint16_t> out(order_.size());
  for (size_t i = 0; i < order_.size(); ++i) out[order_[i]] = support_[i];
  return out;
}

}  // namespace treemorph
