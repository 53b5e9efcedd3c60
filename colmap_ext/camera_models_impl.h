#pragma once

// Templated projection of COLMAP 3.8's camera models (included by
// camera_models.h). Same formulas as COLMAP's camera_models.h.

#include <ceres/jet.h>

#include <cmath>

namespace treemorph {
namespace internal {

using std::atan;
using std::sqrt;
using std::tan;

template <typename T>
inline T FisheyeThetaOverR(T u, T v, const T* k, int num_k, bool* ok) {
  const T r2 = u * u + v * v;
  *ok = r2 > T(1e-16);
  if (!*ok) return T(1);
  using ceres::atan;
  using ceres::sqrt;
  const T r = sqrt(r2);
  const T theta = atan(r);
  const T theta2 = theta * theta;
  T poly = T(1);
  T theta_pow = theta2;
  for (int i = 0; i < num_k; ++i) {
    poly += k[i] * theta_pow;
    theta_pow *= theta2;
  }
  return theta * poly / r;
}

}  // namespace internal

template <typename T>
void ImageFromNormalized(CameraModelId model, const T* p, T u, T v, T* px,
                         T* py) {
  using ceres::atan;
  using ceres::sqrt;
  using ceres::tan;
  T fx, fy, cx, cy;
  T ud = u, vd = v;
  switch (model) {
    case CameraModelId::kSimplePinhole:
      fx = fy = p[0], cx = p[1], cy = p[2];
      break;
    case CameraModelId::kPinhole:
      fx = p[0], fy = p[1], cx = p[2], cy = p[3];
      break;
    case CameraModelId::kSimpleRadial: {
      fx = fy = p[0], cx = p[1], cy = p[2];
      const T radial = p[3] * (u * u + v * v);
      ud = u + u * radial;
      vd = v + v * radial;
      break;
    }
    case CameraModelId::kRadial: {
      fx = fy = p[0], cx = p[1], cy = p[2];
      const T r2 = u * u + v * v;
      const T radial = p[3] * r2 + p[4] * r2 * r2;
      ud = u + u * radial;
      vd = v + v * radial;
      break;
    }
    case CameraModelId::kOpenCv: {
      fx = p[0], fy = p[1], cx = p[2], cy = p[3];
      const T k1 = p[4], k2 = p[5], p1 = p[6], p2 = p[7];
      const T u2 = u * u, v2 = v * v, uv = u * v, r2 = u2 + v2;
      const T radial = k1 * r2 + k2 * r2 * r2;
      ud = u + u * radial + T(2) * p1 * uv + p2 * (r2 + T(2) * u2);
      vd = v + v * radial + T(2) * p2 * uv + p1 * (r2 + T(2) * v2);
      break;
    }
    case CameraModelId::kOpenCvFisheye: {
      fx = p[0], fy = p[1], cx = p[2], cy = p[3];
      bool ok;
      const T s = internal::FisheyeThetaOverR(u, v, p + 4, 4, &ok);
      if (ok) ud = u * s, vd = v * s;
      break;
    }
    case CameraModelId::kFullOpenCv: {
      fx = p[0], fy = p[1], cx = p[2], cy = p[3];
      const T k1 = p[4], k2 = p[5], p1 = p[6], p2 = p[7], k3 = p[8], k4 = p[9],
              k5 = p[10], k6 = p[11];
      const T u2 = u * u, v2 = v * v, uv = u * v, r2 = u2 + v2;
      const T r4 = r2 * r2, r6 = r4 * r2;
      const T radial = (T(1) + k1 * r2 + k2 * r4 + k3 * r6) /
                       (T(1) + k4 * r2 + k5 * r4 + k6 * r6);
      ud = u * radial + T(2) * p1 * uv + p2 * (r2 + T(2) * u2);
      vd = v * radial + T(2) * p2 * uv + p1 * (r2 + T(2) * v2);
      break;
    }
    case CameraModelId::kFov: {
      fx = p[0], fy = p[1], cx = p[2], cy = p[3];
      const T omega = p[4];
      const T omega2 = omega * omega;
      const T radius2 = u * u + v * v;
      const T eps = T(1e-4);
      T factor;
      if (omega2 < eps) {
        factor = (omega2 * radius2) / T(3) - omega2 / T(12) + T(1);
      } else if (radius2 < eps) {
        const T t = tan(omega / T(2));
        factor = (T(-2) * t * (T(4) * radius2 * t * t - T(3))) / (T(3) * omega);
      } else {
        const T radius = sqrt(radius2);
        factor = atan(radius * T(2) * tan(omega / T(2))) / (radius * omega);
      }
      ud = u * factor;
      vd = v * factor;
      break;
    }
    case CameraModelId::kSimpleRadialFisheye: {
      fx = fy = p[0], cx = p[1], cy = p[2];
      bool ok;
      const T s = internal::FisheyeThetaOverR(u, v, p + 3, 1, &ok);
      if (ok) ud = u * s, vd = v * s;
      break;
    }
    case CameraModelId::kRadialFisheye: {
      fx = fy = p[0], cx = p[1], cy = p[2];
      bool ok;
      const T s = internal::FisheyeThetaOverR(u, v, p + 3, 2, &ok);
      if (ok) ud = u * s, vd = v * s;
      break;
    }
    case CameraModelId::kThinPrismFisheye: {
      fx = p[0], fy = p[1], cx = p[2], cy = p[3];
      // As COLMAP: equidistant projection (uu, vv) = theta / r * (u, v)
      // first, then radial (in theta^2), tangential and thin-prism terms all
      // evaluated at (uu, vv).
      const T k1 = p[4], k2 = p[5], p1 = p[6], p2 = p[7], k3 = p[8], k4 = p[9],
              sx1 = p[10], sy1 = p[11];
      bool ok;
      const T s = internal::FisheyeThetaOverR(u, v, p, 0, &ok);
      T uu = u, vv = v;
      if (ok) uu = u * s, vv = v * s;
      const T u2 = uu * uu, v2 = vv * vv, uv = uu * vv, r2 = u2 + v2;
      const T r4 = r2 * r2, r6 = r4 * r2, r8 = r4 * r4;
      const T radial = k1 * r2 + k2 * r4 + k3 * r6 + k4 * r8;
      ud = uu + uu * radial + T(2) * p1 * uv + p2 * (r2 + T(2) * u2) + sx1 * r2;
      vd = vv + vv * radial + T(2) * p2 * uv + p1 * (r2 + T(2) * v2) + sy1 * r2;
      break;
    }
    default:
      fx = fy = T(1), cx = cy = T(0);
      break;
  }
  *px = fx * ud + cx;
  *py = fy * vd + cy;
}

}  // namespace treemorph
