#include "synth/sensor.h"

#include <algorithm>
#include <cmath>

#include "synth/noise.h"

namespace treemorph::synth {

cv::Mat ColorFromRender(const RenderResult& r, double exposure,
                        double noise_sigma, uint64_t seed) {
  const int S = r.supersample;
  const int w = r.width / S, h = r.height / S;
  cv::Mat out(h, w, CV_8UC3);
  const double inv = 1.0 / (S * S);
  const double cxn = 0.5 * (w - 1), cyn = 0.5 * (h - 1);
  const double rmax2 = cxn * cxn + cyn * cyn;
  for (int y = 0; y < h; ++y) {
    cv::Vec3b* row = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < w; ++x) {
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      for (int j = 0; j < S; ++j)
        for (int i = 0; i < S; ++i)
          c += r.radiance[r.Index(x * S + i, y * S + j)].cast<double>();
      c *= inv;
      const double rr = ((x - cxn) * (x - cxn) + (y - cyn) * (y - cyn)) / rmax2;
      const double vignette = 1 - 0.22 * rr;
      const uint64_t hp = Hash(seed, static_cast<uint64_t>(y) * 65536 + x);
      for (int k = 0; k < 3; ++k) {
        const double lin = 1 - std::exp(-exposure * vignette * c[k]);
        double v = 255.0 * std::pow(std::max(0.0, lin), 1 / 2.2);
        const double sigma = std::sqrt(noise_sigma * noise_sigma +
                                       0.02 * noise_sigma * noise_sigma * v);
        v += sigma * HashToNormal(Hash(hp, k));
        row[x][2 - k] =
            static_cast<uint8_t>(std::clamp(std::lround(v), 0l, 255l));
      }
    }
  }
  return out;
}

cv::Mat DepthFromRender(const RenderResult& r, const SensorConfig& sensor,
                        double ir_focal_px, uint64_t seed,
                        cv::Mat* true_depth) {
  const int S = r.supersample;
  const int w = r.width / S, h = r.height / S;
  cv::Mat out(h, w, CV_32F, cv::Scalar(0));
  if (true_depth) *true_depth = cv::Mat(h, w, CV_32F, cv::Scalar(0));
  const double far_cut = 30.0;  // beyond: background without depth
  const double blob_threshold =
      1 - 2.8 * std::sqrt(std::max(0.0, sensor.dropout_blob_fraction));
  const uint32_t blob_seed = static_cast<uint32_t>(Hash(seed, 0xB10B));
  std::vector<double> z;
  for (int y = 0; y < h; ++y) {
    float* row = out.ptr<float>(y);
    for (int x = 0; x < w; ++x) {
      z.clear();
      int far = 0;
      for (int j = 0; j < S; ++j)
        for (int i = 0; i < S; ++i) {
          const double d = r.depth[r.Index(x * S + i, y * S + j)];
          if (std::isfinite(d) && d < far_cut) {
            z.push_back(d);
          } else {
            ++far;
          }
        }
      if (z.empty()) continue;
      std::sort(z.begin(), z.end());
      const double zmin = z.front(), zmax = z.back();
      double mean = 0;
      for (double v : z) mean += v;
      mean /= z.size();
      const uint64_t hp = Hash(seed, static_cast<uint64_t>(y) * 65536 + x);
      const bool edge = far > 0 || zmax - zmin > 0.02 + 0.03 * zmin;
      if (true_depth && !edge)
        true_depth->at<float>(y, x) = static_cast<float>(mean);
      double value;
      if (!edge) {
        value = mean;
      } else {
        const double u = HashToUnit(Hash(hp, 1));
        if (u < sensor.flying_pixel_probability) {
          const double back =
              far > 0 ? zmin + 0.2 + 1.5 * HashToUnit(Hash(hp, 2)) : zmax;
          const double t = 0.1 + 0.8 * HashToUnit(Hash(hp, 3));
          value = zmin + t * (back - zmin);
        } else if (u < sensor.flying_pixel_probability +
                           sensor.edge_dropout_probability) {
          continue;
        } else {
          value = zmin;
        }
      }
      value += StereoDepthSigma(value, sensor, ir_focal_px) *
               HashToNormal(Hash(hp, 4));
      if (value < sensor.depth_min_m || value > sensor.depth_max_m) continue;
      if (HashToUnit(Hash(hp, 5)) < sensor.dropout_probability) continue;
      if (sensor.dropout_blob_fraction > 0 &&
          ValueNoise3(x / 14.0f, y / 14.0f, 0.5f, blob_seed) > blob_threshold) {
        continue;
      }
      row[x] = static_cast<float>(value);
    }
  }
  return out;
}

}  // namespace treemorph::synth
