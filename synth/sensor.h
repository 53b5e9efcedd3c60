#pragma once

// RGB-D sensor model applied to a supersampled render (synth/render.h).
//
// Colour: box-filtered supersamples, exposure, filmic tone curve, sRGB-like
// gamma, vignetting, Gaussian read noise plus shot noise, 8-bit.
// Depth (registered to colour, z along the colour optical axis, metres):
//   * a pixel whose S x S sub-depths agree (spread <= 2 cm + 3% of z) gets
//     their mean plus stereo noise N(0, sigma_z), sigma_z = z^2 sigma_d /
//     (f_ir b);
//   * a pixel on a depth edge is, with flying_pixel_probability, a mixed
//     ("flying") pixel between the foreground and background depth, with
//     edge_dropout_probability a hole, otherwise the foreground depth
//     (stereo edge fattening), each with stereo noise;
//   * random single-pixel dropouts and blob dropouts (smooth image noise
//     above a threshold), no depth outside [depth_min_m, depth_max_m] and
//     none on the sky / far background.
// All noise is hashed from (seed, pixel): independent of threads.

#include <cstdint>
#include <opencv2/core.hpp>

#include "synth/render.h"
#include "synth/synth_config.h"

namespace treemorph::synth {

cv::Mat ColorFromRender(const RenderResult& render, double exposure,
                        double noise_sigma, uint64_t seed);

// Stereo depth noise (one sigma, metres) at depth z.
inline double StereoDepthSigma(double z, const SensorConfig& sensor,
                               double ir_focal_px) {
  return z * z * sensor.disparity_sigma_px /
         (ir_focal_px * sensor.stereo_baseline_m);
}

// CV_32F metres, 0 = no measurement. `true_depth` (optional) receives the
// noise-free mean sub-sample depth (0 where no finite surface).
cv::Mat DepthFromRender(const RenderResult& render, const SensorConfig& sensor,
                        double ir_focal_px, uint64_t seed,
                        cv::Mat* true_depth = nullptr);

}  // namespace treemorph::synth
