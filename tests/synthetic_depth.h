#pragma once

// Test-only helpers: exact depth maps of analytic scenes (planes, spheres,
// vertical cylinders) seen by a pinhole camera, and a camera sequence.
// Used by the TSDF, depth refinement, free-space, annotation propagation,
// side extraction and build_trees tests (header-only: no library links it).

#include <Eigen/Core>
#include <cmath>
#include <limits>
#include <opencv2/core.hpp>
#include <random>
#include <vector>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/geometry.h"

namespace treemorph::test {

inline CameraIntrinsics TestCamera(int width = 640, int height = 480) {
  CameraIntrinsics c;
  c.model = CameraModelId::kPinhole;
  c.width = width;
  c.height = height;
  c.params = {615.0 * width / 640.0, 615.0 * width / 640.0, (width - 1) / 2.0,
              (height - 1) / 2.0};
  return c;
}

// Surface ids of RenderScene's label map.
enum SurfaceId : int { kNoSurface = -1 };

struct AnalyticScene {
  struct PlaneS {
    Eigen::Vector3d point, normal;
  };
  struct SphereS {
    Eigen::Vector3d centre;
    double radius;
  };
  struct CylinderS {  // infinite cylinder
    Eigen::Vector3d point, axis;
    double radius;
  };
  std::vector<PlaneS> planes;
  std::vector<SphereS> spheres;
  std::vector<CylinderS> cylinders;

  // Smallest positive ray parameter s of o + s * d (d not normalised) and
  // the surface id (planes, then spheres, then cylinders, in order).
  bool Intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                 double* s_out, int* id_out) const {
    double best = std::numeric_limits<double>::infinity();
    int best_id = kNoSurface;
    int id = 0;
    for (const auto& p : planes) {
      const double den = p.normal.dot(d);
      if (std::abs(den) > 1e-12) {
        const double s = p.normal.dot(p.point - o) / den;
        if (s > 1e-9 && s < best) best = s, best_id = id;
      }
      ++id;
    }
    auto quad = [&](double a, double b, double c) {
      const double disc = b * b - 4 * a * c;
      if (disc < 0 || a <= 0) return;
      const double sq = std::sqrt(disc);
      for (const double s : {(-b - sq) / (2 * a), (-b + sq) / (2 * a)}) {
        if (s > 1e-9 && s < best) {
          best = s;
          best_id = id;
          break;
        }
      }
    };
    for (const auto& sp : spheres) {
      const Eigen::Vector3d oc = o - sp.centre;
      quad(d.dot(d), 2 * oc.dot(d), oc.dot(oc) - sp.radius * sp.radius);
      ++id;
    }
    for (const auto& cy : cylinders) {
      const Eigen::Vector3d a = cy.axis.normalized();
      const Eigen::Vector3d oc = o - cy.point;
      const Eigen::Vector3d dp = d - d.dot(a) * a;
      const Eigen::Vector3d op = oc - oc.dot(a) * a;
      quad(dp.dot(dp), 2 * op.dot(dp), op.dot(op) - cy.radius * cy.radius);
      ++id;
    }
    if (best_id == kNoSurface) return false;
    *s_out = best;
    *id_out = best_id;
    return true;
  }

  // Exact depth (CV_32F, z along the optical axis, 0 = nothing) and the id
  // of the surface seen at each pixel (CV_32S, kNoSurface = none).
  void Render(const CameraIntrinsics& camera, const Rigid3d& world_from_camera,
              cv::Mat* depth, cv::Mat* ids = nullptr) const {
    *depth = cv::Mat(camera.height, camera.width, CV_32F, cv::Scalar(0));
    if (ids)
      *ids = cv::Mat(camera.height, camera.width, CV_32S, cv::Scalar(-1));
    const Eigen::Matrix3d R = world_from_camera.RotationMatrix();
    const Eigen::Vector3d o = world_from_camera.translation;
    const double fx = camera.FocalX(), fy = camera.FocalY();
    const double cx = camera.PrincipalX(), cy = camera.PrincipalY();
    for (int v = 0; v < camera.height; ++v) {
      for (int u = 0; u < camera.width; ++u) {
        // Camera ray with z = 1, so the parameter s is the depth z.
        const Eigen::Vector3d d =
            R * Eigen::Vector3d((u - cx) / fx, (v - cy) / fy, 1.0);
        double s;
        int id;
        if (Intersect(o, d, &s, &id)) {
          depth->at<float>(v, u) = static_cast<float>(s);
          if (ids) ids->at<int>(v, u) = id;
        }
      }
    }
  }
};

// Camera looking along world +z (x right, y down), at position c, turned by
// yaw_rad about the world y axis.
inline Rigid3d CameraAt(const Eigen::Vector3d& c, double yaw_rad = 0.0) {
  return Rigid3d(
      Eigen::Matrix3d(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitY())), c);
}

// Adds N(0, sigma) noise to every valid pixel.
inline void AddDepthNoise(double sigma, std::mt19937* rng, cv::Mat* depth) {
  std::normal_distribution<float> n(0.0f, static_cast<float>(sigma));
  for (int v = 0; v < depth->rows; ++v) {
    for (int u = 0; u < depth->cols; ++u) {
      float& z = depth->at<float>(v, u);
      if (z > 0) z += n(*rng);
    }
  }
}

// Mixed ("flying") pixels at depth edges: every pixel of the far side of a
// jump larger than min_jump_m (8-neighbourhood) gets the depth
// alpha * near + (1 - alpha) * far with alpha uniform in [0.2, 0.8], so it
// lies at least 20% of the jump off both surfaces; with fixed_alpha in
// (0, 1) every flying pixel uses that alpha (a coherent band of mixed
// pixels, as along a straight edge, where each has neighbours in 3D).
// Returns the mask (CV_8U, 255 = flying) of the pixels changed.
inline cv::Mat AddFlyingPixels(double min_jump_m, std::mt19937* rng,
                               cv::Mat* depth, float fixed_alpha = -1.0f) {
  const cv::Mat exact = depth->clone();
  cv::Mat mask(depth->size(), CV_8U, cv::Scalar(0));
  std::uniform_real_distribution<float> alpha(0.2f, 0.8f);
  for (int v = 1; v + 1 < depth->rows; ++v) {
    for (int u = 1; u + 1 < depth->cols; ++u) {
      const float z = exact.at<float>(v, u);
      if (!(z > 0)) continue;
      float near = z;
      for (int dv = -1; dv <= 1; ++dv) {
        for (int du = -1; du <= 1; ++du) {
          const float q = exact.at<float>(v + dv, u + du);
          if (q > 0 && q < near) near = q;
        }
      }
      if (z - near > min_jump_m) {
        const float a = fixed_alpha > 0 ? fixed_alpha : alpha(*rng);
        depth->at<float>(v, u) = a * near + (1 - a) * z;
        mask.at<uint8_t>(v, u) = 255;
      }
    }
  }
  return mask;
}

}  // namespace treemorph::test
