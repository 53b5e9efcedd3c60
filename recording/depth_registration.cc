#include "recording/depth_registration.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace treemorph::recording {
namespace {
constexpr double kFootprintMargin = 0.15;  // colour pixels
}  // namespace

DepthRegistration::DepthRegistration(const CameraIntrinsics& depth_camera,
                                     const CameraIntrinsics& color_camera,
                                     const Rigid3d& color_from_depth,
                                     double depth_scale,
                                     const DepthRegistrationOptions& options)
    : depth_(depth_camera),
      color_(color_camera),
      R_(color_from_depth.RotationMatrix()),
      t_(color_from_depth.translation),
      scale_(depth_scale),
      options_(options) {
  options.Check();
  if (!(depth_scale > 0) || !std::isfinite(depth_scale)) {
    throw std::invalid_argument("DepthRegistration: depth_scale must be > 0");
  }
  if (depth_.width <= 0 || depth_.height <= 0 || color_.width <= 0 ||
      color_.height <= 0) {
    throw std::invalid_argument("DepthRegistration: cameras need a size");
  }
  const int w = depth_.width, h = depth_.height;
  center_rays_.resize(static_cast<size_t>(w) * h);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      center_rays_[static_cast<size_t>(v) * w + u] =
          depth_.CameraFromImage(Eigen::Vector2d(u, v)).cast<float>();
    }
  }
  if (options_.splat_footprint) {
    corner_rays_.resize(static_cast<size_t>(w + 1) * (h + 1));
    for (int v = 0; v <= h; ++v) {
      for (int u = 0; u <= w; ++u) {
        corner_rays_[static_cast<size_t>(v) * (w + 1) + u] =
            depth_.CameraFromImage(Eigen::Vector2d(u - 0.5, v - 0.5))
                .cast<float>();
      }
    }
  }
}

cv::Mat DepthRegistration::Register(const cv::Mat& depth) const {
  if (depth.type() != CV_16UC1 || depth.cols != depth_.width ||
      depth.rows != depth_.height) {
    throw std::invalid_argument(
        "DepthRegistration::Register: depth must be CV_16UC1 of the depth "
        "camera's size");
  }
  const int w = depth_.width, h = depth_.height;
  const int cw = color_.width, ch = color_.height;
  // z-buffer in metres along the colour axis.
  cv::Mat zbuf(ch, cw, CV_32F,
               cv::Scalar(std::numeric_limits<float>::infinity()));
  const Eigen::Matrix3d& R = R_;
  const bool pinhole = color_.model == CameraModelId::kPinhole;
  const double fx = color_.FocalX(), fy = color_.FocalY();
  const double cx = color_.PrincipalX(), cy = color_.PrincipalY();
  auto to_color = [&](const Eigen::Vector2f& ray, double z, Eigen::Vector2d* px,
                      double* zc) {
    const Eigen::Vector3d x_d(ray.x() * z, ray.y() * z, z);
    const Eigen::Vector3d x_c = R * x_d + t_;
    *zc = x_c.z();
    if (pinhole) {  // the common case, without the model dispatch
      if (!(x_c.z() > 0)) return false;
      *px = Eigen::Vector2d(fx * x_c.x() / x_c.z() + cx,
                            fy * x_c.y() / x_c.z() + cy);
      return true;
    }
    return color_.ImageFromCamera(x_c, px);
  };
  for (int v = 0; v < h; ++v) {
    const uint16_t* row = depth.ptr<uint16_t>(v);
    for (int u = 0; u < w; ++u) {
      if (row[u] == 0) continue;
      const double z = row[u] * scale_;
      Eigen::Vector2d c;
      double zc = 0;
      auto centre = [&]() {
        return to_color(center_rays_[static_cast<size_t>(v) * w + u], z, &c,
                        &zc) &&
               zc > 0;
      };
      int x0, x1, y0, y1;
      if (options_.splat_footprint) {
        // The footprint's bounding box from its two opposite corners (the
        // mapping between neighbouring pixels is nearly affine).
        Eigen::Vector2d a, b;
        double za, zb;
        const bool ok_a = to_color(
            corner_rays_[static_cast<size_t>(v) * (w + 1) + u], z, &a, &za);
        const bool ok_b =
            to_color(corner_rays_[static_cast<size_t>(v + 1) * (w + 1) + u + 1],
                     z, &b, &zb);
        if (!ok_a || !ok_b || !(za > 0) || !(zb > 0)) continue;
        zc = 0.5 * (za + zb);  // the centre's depth (the corners share z_d)
        // Colour pixel centres (integers, OpenCV convention) inside
        // [min, max] of the footprint, grown by kFootprintMargin: two
        // neighbours on one smooth surface have slightly different depths,
        // so their footprints (each at its own depth) can leave slivers
        // between them that would let the background show through.
        x0 = static_cast<int>(
            std::ceil(std::min(a.x(), b.x()) - kFootprintMargin));
        x1 = static_cast<int>(
            std::floor(std::max(a.x(), b.x()) + kFootprintMargin));
        y0 = static_cast<int>(
            std::ceil(std::min(a.y(), b.y()) - kFootprintMargin));
        y1 = static_cast<int>(
            std::floor(std::max(a.y(), b.y()) + kFootprintMargin));
        if (x1 < x0 || y1 < y0 || x1 - x0 > 8 || y1 - y0 > 8) {
          if (!centre()) continue;
          x0 = x1 = static_cast<int>(std::lround(c.x()));
          y0 = y1 = static_cast<int>(std::lround(c.y()));
        }
      } else {
        if (!centre()) continue;
        x0 = x1 = static_cast<int>(std::lround(c.x()));
        y0 = y1 = static_cast<int>(std::lround(c.y()));
      }
      x0 = std::max(x0, 0);
      y0 = std::max(y0, 0);
      x1 = std::min(x1, cw - 1);
      y1 = std::min(y1, ch - 1);
      const float zf = static_cast<float>(zc);
      for (int y = y0; y <= y1; ++y) {
        float* zr = zbuf.ptr<float>(y);
        for (int x = x0; x <= x1; ++x) {
          if (zf < zr[x]) zr[x] = zf;
        }
      }
    }
  }
  cv::Mat out(ch, cw, CV_16UC1, cv::Scalar(0));
  for (int y = 0; y < ch; ++y) {
    const float* zr = zbuf.ptr<float>(y);
    uint16_t* o = out.ptr<uint16_t>(y);
    for (int x = 0; x < cw; ++x) {
      if (!std::isfinite(zr[x])) continue;
      const double units = std::round(zr[x] / scale_);
      o[x] = (units >= 1 && units <= 65535) ? static_cast<uint16_t>(units) : 0;
    }
  }
  return out;
}

}  // namespace treemorph::recording
