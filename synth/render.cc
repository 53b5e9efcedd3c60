#include "synth/render.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <thread>

#include "synth/noise.h"

namespace treemorph::synth {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
using Vec3f = Eigen::Vector3f;
using Vec3 = Eigen::Vector3d;

// Runs body(k) for k in [0, n) on `threads` threads; each k is processed by
// exactly one thread and the result must not depend on which.
template <typename F>
void ParallelFor(int n, int threads, const F& body) {
  threads = std::max(1, std::min(threads, n));
  if (threads == 1) {
    for (int k = 0; k < n; ++k) body(k);
    return;
  }
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) {
    pool.emplace_back([&, t]() {
      for (int k = t; k < n; k += threads) body(k);
    });
  }
  for (std::thread& th : pool) th.join();
}

struct ScreenTri {
  double x[3], y[3];
  float w[3];     // 1/z (perspective) or 1 (orthographic)
  float z[3];     // orthographic depth
  float b[3][2];  // barycentrics (b1, b2) of the vertex in the source tri
  int32_t mesh, tri;
  int x0, x1, y0, y1;  // inclusive sample bounds
};

struct RasterTarget {
  int width = 0, height = 0;
  float* depth = nullptr;
  int32_t* mesh = nullptr;  // optional
  int32_t* tri = nullptr;
  float* b1 = nullptr;
  float* b2 = nullptr;
};

// Finalises bounds; returns false when the triangle covers no sample.
bool SetupBounds(ScreenTri* t, int width, int height) {
  const double minx = std::min({t->x[0], t->x[1], t->x[2]});
  const double maxx = std::max({t->x[0], t->x[1], t->x[2]});
  const double miny = std::min({t->y[0], t->y[1], t->y[2]});
  const double maxy = std::max({t->y[0], t->y[1], t->y[2]});
  if (maxx < 0 || maxy < 0 || minx > width - 1 || miny > height - 1)
    return false;
  t->x0 = std::max(0, static_cast<int>(std::ceil(minx)));
  t->x1 = std::min(width - 1, static_cast<int>(std::floor(maxx)));
  t->y0 = std::max(0, static_cast<int>(std::ceil(miny)));
  t->y1 = std::min(height - 1, static_cast<int>(std::floor(maxy)));
  if (t->x0 > t->x1 || t->y0 > t->y1) return false;
  const double area = (t->x[1] - t->x[0]) * (t->y[2] - t->y[0]) -
                      (t->y[1] - t->y[0]) * (t->x[2] - t->x[0]);
  return std::abs(area) > 1e-12;
}

// Rasterises rows [row0, row1) of the target.
void RasteriseBand(const std::vector<ScreenTri>& tris, bool perspective,
                   int row0, int row1, const RasterTarget& out) {
  for (const ScreenTri& t : tris) {
    if (t.y1 < row0 || t.y0 >= row1) continue;
    double area = (t.x[1] - t.x[0]) * (t.y[2] - t.y[0]) -
                  (t.y[1] - t.y[0]) * (t.x[2] - t.x[0]);
    // Orient counter-clockwise (positive area) by swapping 1 and 2.
    int i0 = 0, i1 = 1, i2 = 2;
    if (area < 0) {
      std::swap(i1, i2);
      area = -area;
    }
    const double ax = t.x[i0], ay = t.y[i0], bx = t.x[i1], by = t.y[i1],
                 cx = t.x[i2], cy = t.y[i2];
    // Edge k is opposite vertex k: E(p) = cross(edge, p - start).
    const double ex[3] = {cx - bx, ax - cx, bx - ax};
    const double ey[3] = {cy - by, ay - cy, by - ay};
    const double sx[3] = {bx, cx, ax}, sy[3] = {by, cy, ay};
    // Top-left rule: include zero on edges that are "top" or "left".
    bool inclusive[3];
    for (int k = 0; k < 3; ++k) {
      inclusive[k] = (ey[k] > 0) || (ey[k] == 0 && ex[k] < 0);
    }
    const float w0 = t.w[i0], w1 = t.w[i1], w2 = t.w[i2];
    const float z0 = t.z[i0], z1 = t.z[i1], z2 = t.z[i2];
    const int ya = std::max(t.y0, row0), yb = std::min(t.y1, row1 - 1);
    const double inv_area = 1.0 / area;
    for (int py = ya; py <= yb; ++py) {
      for (int px = t.x0; px <= t.x1; ++px) {
        double e[3];
        bool inside = true;
        for (int k = 0; k < 3 && inside; ++k) {
          e[k] = ex[k] * (py - sy[k]) - ey[k] * (px - sx[k]);
          inside = e[k] > 0 || (e[k] == 0 && inclusive[k]);
        }
        if (!inside) continue;
        const float l0 = static_cast<float>(e[0] * inv_area);
        const float l1 = static_cast<float>(e[1] * inv_area);
        const float l2 = 1.0f - l0 - l1;
        float z;
        float pw0 = l0 * w0, pw1 = l1 * w1, pw2 = l2 * w2;
        const float sw = pw0 + pw1 + pw2;
        if (perspective) {
          z = 1.0f / sw;
        } else {
          z = l0 * z0 + l1 * z1 + l2 * z2;
        }
        const int idx = py * out.width + px;
        if (!(z < out.depth[idx])) continue;
        out.depth[idx] = z;
        if (out.tri) {
          const float iw = 1.0f / sw;
          pw0 *= iw;
          pw1 *= iw;
          pw2 *= iw;
          out.mesh[idx] = t.mesh;
          out.tri[idx] = t.tri;
          out.b1[idx] = pw0 * t.b[i0][0] + pw1 * t.b[i1][0] + pw2 * t.b[i2][0];
          out.b2[idx] = pw0 * t.b[i0][1] + pw1 * t.b[i1][1] + pw2 * t.b[i2][1];
        }
      }
    }
  }
}

void Rasterise(const std::vector<ScreenTri>& tris, bool perspective,
               int threads, const RasterTarget& out) {
  const int band = 16;
  const int nbands = (out.height + band - 1) / band;
  ParallelFor(nbands, threads, [&](int b) {
    RasteriseBand(tris, perspective, b * band,
                  std::min(out.height, (b + 1) * band), out);
  });
}

// --- Procedural textures ---------------------------------------------------

inline float Clamp01(float x) { return std::min(1.0f, std::max(0.0f, x)); }
inline float Smooth(float a, float b, float x) {
  const float t = Clamp01((x - a) / (b - a));
  return t * t * (3 - 2 * t);
}
inline Vec3f Mix(const Vec3f& a, const Vec3f& b, float t) {
  return a + (b - a) * t;
}

// 2D Worley: nearest feature distance and cell id.
inline void Worley2(float x, float y, uint32_t seed, float* f1, uint32_t* id) {
  const int ix = static_cast<int>(std::floor(x)),
            iy = static_cast<int>(std::floor(y));
  float best = 1e9f;
  uint32_t bid = 0;
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx) {
      const uint32_t h = static_cast<uint32_t>(
          Hash(seed, static_cast<uint64_t>(static_cast<uint32_t>(ix + dx)),
               static_cast<uint64_t>(static_cast<uint32_t>(iy + dy))));
      const float px = ix + dx + (h & 0xFFFF) / 65536.0f;
      const float py = iy + dy + (h >> 16) / 65536.0f;
      const float d = (px - x) * (px - x) + (py - y) * (py - y);
      if (d < best) {
        best = d;
        bid = h;
      }
    }
  *f1 = std::sqrt(best);
  *id = bid;
}

inline float Unit(uint32_t h) { return (h >> 8) * (1.0f / 16777216.0f); }

Vec3f GroundAlbedo(const Vec3f& p) {
  const float x = p.x(), y = p.y();
  const float soil_n = Fbm3(x * 3.0f, y * 3.0f, 0.0f, 6, 11);
  const float fine = Fbm3(x * 45.0f, y * 45.0f, 1.0f, 4, 12);
  Vec3f soil(0.20f, 0.145f, 0.095f);
  soil *= 0.8f + 0.35f * soil_n + 0.25f * fine;
  // Dry grass and green grass patches; less in the herbicide strip.
  const float strip = Smooth(0.25f, 0.7f, std::abs(y));
  const float grass_n = Fbm3(x * 1.3f, y * 1.3f, 2.0f, 4, 13);
  const float grass =
      Clamp01(Smooth(-0.15f, 0.35f, grass_n + 0.45f * strip - 0.2f));
  const float blades = Fbm3(x * 90.0f, y * 90.0f, 3.0f, 3, 14);
  Vec3f green(0.075f, 0.14f, 0.04f);
  const Vec3f dry(0.25f, 0.21f, 0.12f);
  green =
      Mix(green, dry, Clamp01(0.5f + Fbm3(x * 0.7f, y * 0.7f, 5.0f, 3, 15)));
  green *= 0.7f + 0.5f * blades + 0.2f * fine;
  Vec3f c = Mix(soil, green, grass);
  // Pebbles.
  float f1;
  uint32_t id;
  Worley2(x * 22.0f, y * 22.0f, 16, &f1, &id);
  if (Unit(id) < 0.2f && f1 < 0.28f) {
    const float g = 0.14f + 0.14f * Unit(id * 7919u);
    c = Mix(c, Vec3f(g, g * 0.95f, g * 0.88f), Smooth(0.28f, 0.2f, f1));
  }
  // Fallen leaves.
  Worley2(x * 9.0f, y * 9.0f, 17, &f1, &id);
  if (Unit(id) < 0.12f && f1 < 0.22f) {
    c = Mix(c, Vec3f(0.30f, 0.2f, 0.07f) * (0.7f + 0.6f * Unit(id >> 3)),
            Smooth(0.22f, 0.15f, f1));
  }
  return c;
}

Vec3f BarkAlbedo(const Vec3f& p, uint32_t variant, bool smooth) {
  const float s = static_cast<float>(variant % 1000);
  const float furrow =
      Fbm3(p.x() * 70.0f + s, p.y() * 70.0f, p.z() * 7.0f, 4, 21);
  const float blotch =
      Fbm3(p.x() * 6.0f, p.y() * 6.0f, p.z() * 4.0f + s, 4, 22);
  const float fine =
      Fbm3(p.x() * 200.0f, p.y() * 200.0f, p.z() * 120.0f, 2, 23);
  Vec3f c(0.17f, 0.125f, 0.095f);
  if (smooth) c = Vec3f(0.20f, 0.16f, 0.12f);
  c *= 0.75f + (smooth ? 0.2f : 0.55f) * furrow + 0.15f * fine;
  const Vec3f lichen(0.28f, 0.30f, 0.22f);
  c = Mix(c, lichen, Clamp01(blotch * 1.5f - 0.2f) * 0.6f);
  float f1;
  uint32_t id;
  Worley2(p.x() * 80.0f + p.y() * 80.0f, p.z() * 35.0f, variant, &f1, &id);
  if (f1 < 0.12f) c = Mix(c, Vec3f(0.33f, 0.27f, 0.2f), 0.7f);
  return c;
}

Vec3f LeafAlbedo(const Vec3f& p, uint32_t variant, uint32_t tri) {
  const uint32_t leaf = tri / 2;
  const uint64_t h = Hash(variant, leaf);
  const float u1 = static_cast<float>(HashToUnit(h));
  const float u2 = static_cast<float>(HashToUnit(SplitMix64(h)));
  Vec3f c(0.055f + 0.04f * u1, 0.15f + 0.08f * u2, 0.03f + 0.025f * u1);
  if (u1 > 0.93f) c = Vec3f(0.22f, 0.24f, 0.05f);   // yellowing leaf
  if (u2 > 0.985f) c = Vec3f(0.45f, 0.06f, 0.04f);  // an apple-red speck
  const float n = Fbm3(p.x() * 160.0f, p.y() * 160.0f, p.z() * 160.0f, 2, 31);
  return c * (0.85f + 0.3f * n);
}

Vec3f PoleAlbedo(const Vec3f& p, uint32_t variant) {
  const float grain =
      Fbm3(p.x() * 60.0f, p.y() * 60.0f, p.z() * 3.0f, 4, 41 + variant % 97);
  const float stain = Fbm3(p.x() * 4.0f, p.y() * 4.0f, p.z() * 2.0f, 3, 42);
  Vec3f c(0.36f, 0.31f, 0.23f);
  c *= 0.75f + 0.35f * grain + 0.2f * stain;
  if (std::fmod(p.z() + 10.0f, 0.9f) < 0.015f) c *= 0.5f;  // staple marks
  return c;
}

// Dry bamboo cane: tan-yellow with fine streaks along the cane, weathered
// grey patches and darker nodes every 0.22-0.34 m.
Vec3f StakeAlbedo(const Vec3f& p, uint32_t variant) {
  const float streak =
      Fbm3(p.x() * 320.0f, p.y() * 320.0f, p.z() * 5.0f, 3, 81 + variant % 89);
  const float weather = Fbm3(p.x() * 9.0f, p.y() * 9.0f, p.z() * 3.0f, 3, 82);
  Vec3f c(0.50f, 0.39f, 0.17f);
  c *= 0.85f + 0.25f * Unit(variant) + 0.22f * streak;
  c = Mix(c, Vec3f(0.34f, 0.31f, 0.24f), Clamp01(weather * 1.4f) * 0.45f);
  const float spacing = 0.22f + 0.12f * Unit(variant * 2654435761u);
  const float phase = spacing * Unit(variant * 40503u + 7);
  const float dz = std::fmod(p.z() + 10.0f + phase, spacing);
  if (dz < 0.012f) c = Mix(c, Vec3f(0.27f, 0.19f, 0.08f), 0.75f);  // node
  return c;
}

Vec3f HedgeAlbedo(const Vec3f& p, uint32_t variant) {
  float f1;
  uint32_t id;
  Worley2(p.x() * 25.0f, p.z() * 25.0f, variant, &f1, &id);
  const float n = Fbm3(p.x() * 6.0f, p.z() * 6.0f, p.y(), 4, 51);
  Vec3f c(0.05f + 0.03f * Unit(id), 0.12f + 0.06f * Unit(id >> 4), 0.03f);
  c *= 0.55f + 0.45f * Smooth(0.6f, 0.1f, f1) + 0.3f * n;
  if (n < -0.35f) c = Vec3f(0.03f, 0.03f, 0.025f);  // holes: dark interior
  return c;
}

Vec3f FarAlbedo(const Vec3f& p, const Eigen::Vector2f& center) {
  const float a = std::atan2(p.y() - center.y(), p.x() - center.x());
  const float z = p.z();
  const float n = Fbm3(a * 60.0f, z * 1.2f, 0.0f, 5, 61);
  const float tree_line = 2.5f + 1.5f * Fbm3(a * 25.0f, 0.0f, 1.0f, 3, 62);
  Vec3f c;
  if (z < tree_line) {
    c = Vec3f(0.06f, 0.10f, 0.05f) * (0.7f + 0.6f * n);
  } else {
    c = Vec3f(0.16f, 0.20f, 0.14f) * (0.8f + 0.4f * n);
  }
  return c;
}

Vec3f SkyRadiance(const Vec3& dir, const Lighting& l) {
  const float el = static_cast<float>(std::max(-0.2, dir.z()));
  Vec3f c = Mix(l.sky_horizon, l.sky_zenith, Smooth(0.0f, 0.6f, el));
  if (dir.z() > 0.02) {
    const float u = static_cast<float>(dir.x() / dir.z()),
                v = static_cast<float>(dir.y() / dir.z());
    const float cl = Fbm3(u * 1.5f, v * 1.5f, 0.3f, 5, l.cloud_seed);
    c = Mix(c, Vec3f(1.0f, 1.0f, 1.0f) * 1.1f, Smooth(0.0f, 0.5f, cl) * 0.8f);
  }
  const float sun = static_cast<float>(std::max(0.0, dir.dot(l.to_sun)));
  c += l.sun_color *
       (0.25f * std::pow(sun, 8.0f) + 3.0f * std::pow(sun, 600.0f));
  return c * 1.6f;
}

// --- Scene to screen --------------------------------------------------------

struct CameraGeometry {
  Eigen::Matrix3d cam_from_world_r;
  Vec3 cam_from_world_t;
  Vec3 center;  // camera centre, world
};

bool BoxVisible(const Eigen::AlignedBox3f& box, const CameraGeometry& cg,
                double tan_x, double tan_y) {
  // Conservative test against the frustum's side planes and the near plane.
  bool out[5] = {true, true, true, true, true};
  for (int k = 0; k < 8; ++k) {
    const Vec3 w = box.corner(static_cast<Eigen::AlignedBox3f::CornerType>(k))
                       .cast<double>();
    const Vec3 c = cg.cam_from_world_r * w + cg.cam_from_world_t;
    if (c.z() >= 0.05) out[0] = false;
    if (c.x() + tan_x * c.z() >= 0) out[1] = false;
    if (c.x() - tan_x * c.z() <= 0) out[2] = false;
    if (c.y() + tan_y * c.z() >= 0) out[3] = false;
    if (c.y() - tan_y * c.z() <= 0) out[4] = false;
  }
  return !(out[0] || out[1] || out[2] || out[3] || out[4]);
}

// Clips a triangle against z >= near and appends the screen triangles.
void ClipAndProject(const Vec3f c[3], int32_t mesh, int32_t tri, double fx,
                    double fy, double cx, double cy, float near, int width,
                    int height, std::vector<ScreenTri>* out) {
  struct V {
    Vec3f p;
    float b1, b2;
  };
  V in[3] = {{c[0], 0, 0}, {c[1], 1, 0}, {c[2], 0, 1}};
  V poly[4];
  int n = 0;
  for (int k = 0; k < 3; ++k) {
    const V& a = in[k];
    const V& b = in[(k + 1) % 3];
    const bool ain = a.p.z() >= near, bin = b.p.z() >= near;
    if (ain) poly[n++] = a;
    if (ain != bin) {
      const float t = (near - a.p.z()) / (b.p.z() - a.p.z());
      V v;
      v.p = a.p + t * (b.p - a.p);
      v.p.z() = near;
      v.b1 = a.b1 + t * (b.b1 - a.b1);
      v.b2 = a.b2 + t * (b.b2 - a.b2);
      if (n < 4) poly[n++] = v;
    }
  }
  for (int k = 1; k + 1 < n; ++k) {
    ScreenTri s;
    const V* vs[3] = {&poly[0], &poly[k], &poly[k + 1]};
    for (int j = 0; j < 3; ++j) {
      const float iz = 1.0f / vs[j]->p.z();
      s.x[j] = fx * vs[j]->p.x() * iz + cx;
      s.y[j] = fy * vs[j]->p.y() * iz + cy;
      s.w[j] = iz;
      s.z[j] = vs[j]->p.z();
      s.b[j][0] = vs[j]->b1;
      s.b[j][1] = vs[j]->b2;
    }
    s.mesh = mesh;
    s.tri = tri;
    if (SetupBounds(&s, width, height)) out->push_back(s);
  }
}

}  // namespace

Vec3f WindOffset(const SceneConfig& config, int tree, uint32_t leaf, double t) {
  const uint64_t h = Hash(0xA11CEull + static_cast<uint64_t>(tree), leaf);
  const double f = config.wind_frequency_hz * 2 * M_PI;
  const double p1 = HashToUnit(h) * 2 * M_PI;
  const double p2 = HashToUnit(SplitMix64(h)) * 2 * M_PI;
  const double p3 = HashToUnit(SplitMix64(h + 1)) * 2 * M_PI;
  const double fr = 0.7 + 0.6 * HashToUnit(SplitMix64(h + 2));
  const double gust = 0.65 + 0.35 * std::sin(0.8 * t + tree * 1.7);
  const double a = config.wind_leaf_amplitude_m * gust;
  return Vec3f(static_cast<float>(a * std::sin(f * fr * t + p1)),
               static_cast<float>(a * std::sin(f * fr * 1.13 * t + p2)),
               static_cast<float>(0.7 * a * std::sin(f * fr * 0.87 * t + p3)));
}

float ShadowMap::Visibility(const Vec3& x) const {
  if (depth.empty()) return 1.0f;
  const Vec3 l = light_from_world * x;
  const double u = (l.x() - u0) / texel - 0.5, v = (l.y() - v0) / texel - 0.5;
  const int iu = static_cast<int>(std::lround(u)),
            iv = static_cast<int>(std::lround(v));
  const float d = static_cast<float>(l.z());
  int lit = 0, total = 0;
  for (int dv = -1; dv <= 1; ++dv) {
    for (int du = -1; du <= 1; ++du) {
      const int a = iu + du, b = iv + dv;
      ++total;
      if (a < 0 || b < 0 || a >= width || b >= height) {
        ++lit;
        continue;
      }
      if (d <= depth[static_cast<size_t>(b) * width + a] + 0.025f) ++lit;
    }
  }
  return static_cast<float>(lit) / total;
}

Lighting MakeLighting(const LightConfig& light, uint32_t seed) {
  Lighting l;
  const double az = light.sun_azimuth_deg * M_PI / 180;
  const double el = light.sun_elevation_deg * M_PI / 180;
  l.to_sun = Vec3(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az),
                  std::sin(el));
  const float warm = static_cast<float>(std::max(0.0, -light.sky_hue_shift));
  const float cold = static_cast<float>(std::max(0.0, light.sky_hue_shift));
  const float low_sun = static_cast<float>(1.0 - std::min(1.0, el / 0.6));
  Vec3f sun(1.0f, 0.96f - 0.12f * low_sun, 0.88f - 0.25f * low_sun);
  sun = Mix(sun, Vec3f(1.0f, 0.75f, 0.5f), warm);
  sun = Mix(sun, Vec3f(0.9f, 0.95f, 1.0f), cold);
  l.sun_color = sun * static_cast<float>(light.sun_intensity) * 2.2f;
  Vec3f sky(0.55f, 0.68f, 0.9f);
  sky = Mix(sky, Vec3f(0.8f, 0.7f, 0.6f), warm);
  sky = Mix(sky, Vec3f(0.78f, 0.8f, 0.82f), cold);
  l.sky_color = sky * static_cast<float>(light.sky_intensity) * 1.4f;
  l.sky_zenith =
      Mix(Vec3f(0.22f, 0.42f, 0.85f), Vec3f(0.6f, 0.62f, 0.66f), cold);
  l.sky_horizon =
      Mix(Vec3f(0.72f, 0.8f, 0.9f), Vec3f(0.85f, 0.7f, 0.55f), warm);
  l.cloud_seed = seed;
  return l;
}

ShadowMap RenderShadowMap(const Scene& scene, const Lighting& lighting,
                          int threads) {
  ShadowMap sm;
  const Vec3 zl = -lighting.to_sun;  // light travel direction
  const Vec3 ref = std::abs(zl.z()) < 0.95 ? Vec3::UnitZ() : Vec3::UnitX();
  const Vec3 xl = ref.cross(zl).normalized();
  const Vec3 yl = zl.cross(xl).normalized();
  sm.light_from_world.row(0) = xl.transpose();
  sm.light_from_world.row(1) = yl.transpose();
  sm.light_from_world.row(2) = zl.transpose();
  Eigen::AlignedBox3d lb;
  lb.setEmpty();
  for (int k = 0; k < 8; ++k) {
    lb.extend(sm.light_from_world *
              scene.shadow_bounds.corner(
                  static_cast<Eigen::AlignedBox3d::CornerType>(k)));
  }
  sm.u0 = lb.min().x();
  sm.v0 = lb.min().y();
  sm.width = static_cast<int>(std::ceil(lb.sizes().x() / sm.texel));
  sm.height = static_cast<int>(std::ceil(lb.sizes().y() / sm.texel));
  sm.depth.assign(static_cast<size_t>(sm.width) * sm.height, kInf);
  const Eigen::AlignedBox3f sbf = scene.shadow_bounds.cast<float>();
  std::vector<ScreenTri> tris;
  for (size_t mi = 0; mi < scene.meshes.size(); ++mi) {
    const Mesh& m = scene.meshes[mi];
    if (m.part == Part::kFar || !m.bounds.intersects(sbf)) continue;
    if (m.part == Part::kGround && m.bounds.sizes().x() > 5) continue;
    for (size_t ti = 0; ti < m.triangles.size(); ++ti) {
      ScreenTri s;
      for (int j = 0; j < 3; ++j) {
        const Vec3 l = sm.light_from_world *
                       m.positions[m.triangles[ti][j]].cast<double>();
        s.x[j] = (l.x() - sm.u0) / sm.texel - 0.5;
        s.y[j] = (l.y() - sm.v0) / sm.texel - 0.5;
        s.w[j] = 1;
        s.z[j] = static_cast<float>(l.z());
        s.b[j][0] = s.b[j][1] = 0;
      }
      s.mesh = static_cast<int32_t>(mi);
      s.tri = static_cast<int32_t>(ti);
      if (SetupBounds(&s, sm.width, sm.height)) tris.push_back(s);
    }
  }
  RasterTarget target;
  target.width = sm.width;
  target.height = sm.height;
  target.depth = sm.depth.data();
  Rasterise(tris, false, threads, target);
  return sm;
}

RenderResult RenderFrame(const Scene& scene, const PinholeView& view,
                         double time_s, const Lighting& lighting,
                         int supersample, int threads) {
  const int S = supersample;
  RenderResult r;
  r.supersample = S;
  r.width = view.width * S;
  r.height = view.height * S;
  const size_t n = static_cast<size_t>(r.width) * r.height;
  r.depth.assign(n, kInf);
  r.mesh.assign(n, -1);
  std::vector<int32_t> tri(n, -1);
  std::vector<float> b1(n, 0), b2(n, 0);
  const double fx = view.fx * S, fy = view.fy * S;
  const double cx = (view.cx + 0.5) * S - 0.5, cy = (view.cy + 0.5) * S - 0.5;

  CameraGeometry cg;
  const Rigid3d cam_from_world = view.world_from_camera.Inverse();
  cg.cam_from_world_r = cam_from_world.RotationMatrix();
  cg.cam_from_world_t = cam_from_world.translation;
  cg.center = view.world_from_camera.translation;
  const double tan_x =
      (std::max(view.cx, view.width - 1 - view.cx) + 2) / view.fx;
  const double tan_y =
      (std::max(view.cy, view.height - 1 - view.cy) + 2) / view.fy;

  // Visible meshes and their camera-space vertices (with wind).
  std::vector<int> visible;
  for (size_t mi = 0; mi < scene.meshes.size(); ++mi) {
    if (BoxVisible(scene.meshes[mi].bounds, cg, tan_x, tan_y)) {
      visible.push_back(static_cast<int>(mi));
    }
  }
  std::vector<std::vector<Vec3f>> cam_pos(scene.meshes.size());
  ParallelFor(static_cast<int>(visible.size()), threads, [&](int k) {
    const Mesh& m = scene.meshes[visible[k]];
    std::vector<Vec3f>& out = cam_pos[visible[k]];
    out.resize(m.positions.size());
    const bool wind =
        !m.leaf_id.empty() && scene.config.scene.wind_leaf_amplitude_m > 0;
    uint32_t last_leaf = 0xFFFFFFFFu;
    Vec3f offset = Vec3f::Zero();
    for (size_t v = 0; v < m.positions.size(); ++v) {
      Vec3 p = m.positions[v].cast<double>();
      if (wind) {
        if (m.leaf_id[v] != last_leaf) {
          last_leaf = m.leaf_id[v];
          offset = WindOffset(scene.config.scene, m.tree, last_leaf, time_s);
        }
        p += (m.wind_weight[v] * offset).cast<double>();
      }
      out[v] = (cg.cam_from_world_r * p + cg.cam_from_world_t).cast<float>();
    }
  });
  // Screen triangles, per mesh then concatenated in mesh order.
  std::vector<std::vector<ScreenTri>> per_mesh(visible.size());
  const float near = 0.05f;
  ParallelFor(static_cast<int>(visible.size()), threads, [&](int k) {
    const Mesh& m = scene.meshes[visible[k]];
    const std::vector<Vec3f>& cp = cam_pos[visible[k]];
    for (size_t ti = 0; ti < m.triangles.size(); ++ti) {
      const Eigen::Vector3i& t = m.triangles[ti];
      const Vec3f c[3] = {cp[t[0]], cp[t[1]], cp[t[2]]};
      if (c[0].z() < near && c[1].z() < near && c[2].z() < near) continue;
      ClipAndProject(c, visible[k], static_cast<int32_t>(ti), fx, fy, cx, cy,
                     near, r.width, r.height, &per_mesh[k]);
    }
  });
  std::vector<ScreenTri> tris;
  size_t total = 0;
  for (const auto& v : per_mesh) total += v.size();
  tris.reserve(total);
  for (const auto& v : per_mesh) tris.insert(tris.end(), v.begin(), v.end());
  per_mesh.clear();

  RasterTarget target;
  target.width = r.width;
  target.height = r.height;
  target.depth = r.depth.data();
  target.mesh = r.mesh.data();
  target.tri = tri.data();
  target.b1 = b1.data();
  target.b2 = b2.data();
  Rasterise(tris, true, threads, target);
  tris.clear();
  tris.shrink_to_fit();

  // Deferred shading.
  r.radiance.assign(n, Vec3f::Zero());
  const Eigen::Matrix3d world_from_cam_r =
      view.world_from_camera.RotationMatrix();
  const Eigen::Vector2f far_center = scene.far_center.cast<float>();
  const int rows_per_job = 8;
  const int jobs = (r.height + rows_per_job - 1) / rows_per_job;
  // A pixel whose samples all see the same mesh is shaded once (its first
  // sample) and the value copied: geometry edges keep full supersampling.
  auto shade = [&](int x, int y) -> Vec3f {
    const size_t i = static_cast<size_t>(y) * r.width + x;
    const Vec3 ray_c((x - cx) / fx, (y - cy) / fy, 1.0);
    const Vec3 ray_w = (world_from_cam_r * ray_c).normalized();
    if (r.mesh[i] < 0) {
      return SkyRadiance(ray_w, lighting);
    }
    const Mesh& m = scene.meshes[r.mesh[i]];
    const Eigen::Vector3i& t = m.triangles[tri[i]];
    const float w1 = b1[i], w2 = b2[i], w0 = 1 - w1 - w2;
    const Vec3f rest = w0 * m.positions[t[0]] + w1 * m.positions[t[1]] +
                       w2 * m.positions[t[2]];
    Vec3 normal;
    if (!m.normals.empty()) {
      normal =
          (w0 * m.normals[t[0]] + w1 * m.normals[t[1]] + w2 * m.normals[t[2]])
              .cast<double>()
              .normalized();
    } else {
      const std::vector<Vec3f>& cp = cam_pos[r.mesh[i]];
      const Vec3f e1 = cp[t[1]] - cp[t[0]], e2 = cp[t[2]] - cp[t[0]];
      normal = world_from_cam_r * e1.cross(e2).cast<double>().normalized();
    }
    const Vec3 to_cam = -ray_w;
    bool flipped = false;
    if (normal.dot(to_cam) < 0 && (m.two_sided_light || m.normals.empty())) {
      normal = -normal;
      flipped = true;
    }
    (void)flipped;
    Vec3f albedo = Vec3f::Constant(0.2f);
    switch (m.material) {
      case Material::kGround:
        albedo = GroundAlbedo(rest);
        break;
      case Material::kBark:
        albedo = BarkAlbedo(rest, m.variant, false);
        break;
      case Material::kBranch:
        albedo = BarkAlbedo(rest, m.variant, true);
        break;
      case Material::kLeaf:
        albedo = LeafAlbedo(rest, m.variant, tri[i]);
        break;
      case Material::kPole:
        albedo = PoleAlbedo(rest, m.variant);
        break;
      case Material::kWire:
        albedo = Vec3f(0.32f, 0.33f, 0.34f);
        break;
      case Material::kWeed: {
        const uint64_t h = Hash(m.variant, static_cast<uint64_t>(tri[i]));
        const float u = static_cast<float>(HashToUnit(h));
        albedo = Mix(Vec3f(0.07f, 0.15f, 0.035f), Vec3f(0.28f, 0.25f, 0.12f),
                     u * u) *
                 (0.75f + 0.5f * static_cast<float>(HashToUnit(SplitMix64(h))));
        break;
      }
      case Material::kStone: {
        const float nn =
            Fbm3(rest.x() * 40, rest.y() * 40, rest.z() * 40, 4, 71);
        const float g = 0.25f + 0.1f * Unit(m.variant);
        albedo = Vec3f(g, g * 0.96f, g * 0.9f) * (0.8f + 0.35f * nn);
        break;
      }
      case Material::kHedge:
        albedo = HedgeAlbedo(rest, m.variant);
        break;
      case Material::kFar:
        albedo = FarAlbedo(rest, far_center);
        break;
      case Material::kStake:
        albedo = StakeAlbedo(rest, m.variant);
        break;
    }
    float ao = 1.0f;
    if (!m.ambient.empty()) {
      ao = w0 * m.ambient[t[0]] + w1 * m.ambient[t[1]] + w2 * m.ambient[t[2]];
    }
    const double ndl = normal.dot(lighting.to_sun);
    float sun = static_cast<float>(std::max(0.0, ndl));
    if (m.two_sided_light && ndl < 0) sun = static_cast<float>(-0.3 * ndl);
    if (lighting.shadow && sun > 0 && m.part != Part::kFar) {
      sun *= lighting.shadow->Visibility(rest.cast<double>());
    }
    const float sky = ao * static_cast<float>(0.6 + 0.4 * normal.z());
    Vec3f c = albedo.cwiseProduct(lighting.sun_color * sun +
                                  lighting.sky_color * sky);
    if (m.material == Material::kLeaf || m.material == Material::kWire) {
      const Vec3 hv = (lighting.to_sun + to_cam).normalized();
      const float spec =
          static_cast<float>(std::pow(std::max(0.0, normal.dot(hv)), 40.0));
      c += lighting.sun_color * (0.05f * spec * sun);
    }
    if (m.part == Part::kFar) {
      c = Mix(c, lighting.sky_horizon * 1.3f, 0.45f);
    } else {
      const float haze = Clamp01(static_cast<float>(r.depth[i] / 400.0));
      c = Mix(c, lighting.sky_horizon, haze);
    }
    return c;
  };
  const int pixel_rows = view.height;
  const int pixel_jobs = (pixel_rows + rows_per_job - 1) / rows_per_job;
  (void)jobs;
  ParallelFor(pixel_jobs, threads, [&](int job) {
    for (int py = job * rows_per_job;
         py < std::min(pixel_rows, (job + 1) * rows_per_job); ++py) {
      for (int px = 0; px < view.width; ++px) {
        const int32_t m0 = r.mesh[r.Index(px * S, py * S)];
        bool uniform = m0 >= 0;
        for (int j = 0; j < S && uniform; ++j)
          for (int i = 0; i < S && uniform; ++i)
            uniform = r.mesh[r.Index(px * S + i, py * S + j)] == m0;
        if (uniform) {
          const Vec3f c = shade(px * S, py * S);
          for (int j = 0; j < S; ++j)
            for (int i = 0; i < S; ++i)
              r.radiance[r.Index(px * S + i, py * S + j)] = c;
        } else {
          for (int j = 0; j < S; ++j)
            for (int i = 0; i < S; ++i)
              r.radiance[r.Index(px * S + i, py * S + j)] =
                  shade(px * S + i, py * S + j);
        }
      }
    }
  });
  return r;
}

}  // namespace treemorph::synth
