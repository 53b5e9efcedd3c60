#pragma once

// CPU renderer of the synthetic row: a deterministic, multi-threaded z-buffer
// rasteriser over the scene's triangles, supersampled, with deferred shading
// by procedural textures evaluated in surface (rest-position) coordinates, so
// that a surface point looks the same from every frame. Sun with a shadow
// map, sky ambient, sky dome and a far background ring (beyond sensor range).
//
// Pixel convention: OpenCV (centre of the top-left pixel at 0, 0). With
// supersampling S, sample (i, j) sits at pixel ((i + 0.5) / S - 0.5, ...).

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "colmap_ext/geometry.h"
#include "synth/scene.h"

namespace treemorph::synth {

struct PinholeView {
  double fx = 500, fy = 500, cx = 319.5, cy = 239.5;
  int width = 640, height = 480;
  Rigid3d world_from_camera;
};

// Orthographic depth map seen from the sun (rest geometry).
struct ShadowMap {
  Eigen::Matrix3d light_from_world = Eigen::Matrix3d::Identity();
  double u0 = 0, v0 = 0, texel = 0.012;
  int width = 0, height = 0;
  std::vector<float> depth;  // along the light direction; +inf = empty
  // Fraction of the sun visible at x (3x3 percentage-closer filter).
  float Visibility(const Eigen::Vector3d& x) const;
};

struct Lighting {
  Eigen::Vector3d to_sun = Eigen::Vector3d(0, 0, 1);  // unit, world
  Eigen::Vector3f sun_color = Eigen::Vector3f::Ones();
  Eigen::Vector3f sky_color = Eigen::Vector3f::Constant(0.4f);
  Eigen::Vector3f sky_zenith = Eigen::Vector3f(0.25f, 0.45f, 0.9f);
  Eigen::Vector3f sky_horizon = Eigen::Vector3f(0.75f, 0.82f, 0.92f);
  uint32_t cloud_seed = 0;
  const ShadowMap* shadow = nullptr;  // nullptr = no shadows
};

Lighting MakeLighting(const LightConfig& light, uint32_t seed);
ShadowMap RenderShadowMap(const Scene& scene, const Lighting& lighting,
                          int threads);

// Per-sample render result (sample grid width*S x height*S).
struct RenderResult {
  int supersample = 1;
  int width = 0, height = 0;  // sample grid
  std::vector<float> depth;   // z along the optical axis; +inf = no surface
  std::vector<int32_t> mesh;  // mesh index, -1 = sky
  std::vector<Eigen::Vector3f> radiance;  // linear RGB
  int Index(int x, int y) const { return y * width + x; }
};

// Renders the scene at time `time_s` (drives the leaf wind).
RenderResult RenderFrame(const Scene& scene, const PinholeView& view,
                         double time_s, const Lighting& lighting,
                         int supersample, int threads);

// Leaf wind displacement of leaf `leaf` of tree `tree` at time t (world).
Eigen::Vector3f WindOffset(const SceneConfig& config, int tree, uint32_t leaf,
                           double t);

}  // namespace treemorph::synth
