#include "synth/noise.h"

namespace treemorph::synth {
namespace {

inline uint32_t Hash32(int32_t x, int32_t y, int32_t z, uint32_t seed) {
  uint32_t h = seed * 0x9E3779B1u;
  h ^= static_cast<uint32_t>(x) * 0x85EBCA6Bu;
  h = (h << 13) | (h >> 19);
  h ^= static_cast<uint32_t>(y) * 0xC2B2AE35u;
  h = (h << 17) | (h >> 15);
  h ^= static_cast<uint32_t>(z) * 0x27D4EB2Fu;
  h ^= h >> 16;
  h *= 0x7FEB352Du;
  h ^= h >> 15;
  h *= 0x846CA68Bu;
  h ^= h >> 16;
  return h;
}

inline float Lattice(int32_t x, int32_t y, int32_t z, uint32_t seed) {
  return static_cast<float>(Hash32(x, y, z, seed) >> 8) * (2.0f / 16777216.0f) -
         1.0f;
}

inline float Fade(float t) { return t * t * (3.0f - 2.0f * t); }

}  // namespace

float ValueNoise3(float x, float y, float z, uint32_t seed) {
  const float fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
  const int32_t ix = static_cast<int32_t>(fx), iy = static_cast<int32_t>(fy),
                iz = static_cast<int32_t>(fz);
  const float tx = Fade(x - fx), ty = Fade(y - fy), tz = Fade(z - fz);
  float c[2][2][2];
  for (int dz = 0; dz < 2; ++dz)
    for (int dy = 0; dy < 2; ++dy)
      for (int dx = 0; dx < 2; ++dx)
        c[dz][dy][dx] = Lattice(ix + dx, iy + dy, iz + dz, seed);
  auto lerp = [](float a, float b, float t) { return a + (b - a) * t; };
  const float y0 = lerp(lerp(c[0][0][0], c[0][0][1], tx),
                        lerp(c[0][1][0], c[0][1][1], tx), ty);
  const float y1 = lerp(lerp(c[1][0][0], c[1][0][1], tx),
                        lerp(c[1][1][0], c[1][1][1], tx), ty);
  return lerp(y0, y1, tz);
}

float Fbm3(float x, float y, float z, int octaves, uint32_t seed) {
  float sum = 0, amp = 1, norm = 0;
  for (int o = 0; o < octaves; ++o) {
    sum += amp * ValueNoise3(x, y, z, seed + 131u * o);
    norm += amp;
    amp *= 0.5f;
    // Rotate-ish the lattice between octaves to hide axis alignment.
    const float nx = 1.6f * x + 1.2f * y + 0.31f;
    const float ny = -1.2f * x + 1.6f * y + 0.77f;
    x = nx;
    y = ny;
    z = 2.0f * z + 0.53f;
  }
  return sum / norm;
}

Worley Worley3(float x, float y, float z, uint32_t seed) {
  const int32_t ix = static_cast<int32_t>(std::floor(x)),
                iy = static_cast<int32_t>(std::floor(y)),
                iz = static_cast<int32_t>(std::floor(z));
  Worley w{1e9f, 1e9f, 0};
  for (int dz = -1; dz <= 1; ++dz)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const uint32_t h = Hash32(ix + dx, iy + dy, iz + dz, seed);
        const float px = ix + dx + (h & 1023) / 1024.0f;
        const float py = iy + dy + ((h >> 10) & 1023) / 1024.0f;
        const float pz = iz + dz + ((h >> 20) & 1023) / 1024.0f;
        const float d = std::sqrt((px - x) * (px - x) + (py - y) * (py - y) +
                                  (pz - z) * (pz - z));
        if (d < w.f1) {
          w.f2 = w.f1;
          w.f1 = d;
          w.id = h;
        } else if (d < w.f2) {
          w.f2 = d;
        }
      }
  return w;
}

}  // namespace treemorph::synth
