#pragma once

// Deterministic hashing and procedural noise for the synthetic row: every
// random number of the generator is a pure function of (seed, indices), so the
// output does not depend on thread scheduling.

#include <cmath>
#include <cstdint>

namespace treemorph::synth {

inline uint64_t SplitMix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

inline uint64_t Hash(uint64_t a, uint64_t b) {
  return SplitMix64(a ^ SplitMix64(b + 0x632BE59BD9B4E019ull));
}
inline uint64_t Hash(uint64_t a, uint64_t b, uint64_t c) {
  return Hash(Hash(a, b), c);
}
inline uint64_t Hash(uint64_t a, uint64_t b, uint64_t c, uint64_t d) {
  return Hash(Hash(Hash(a, b), c), d);
}

// Uniform in [0, 1).
inline double HashToUnit(uint64_t h) {
  return static_cast<double>(h >> 11) * (1.0 / 9007199254740992.0);
}

// Standard normal from a hash (Box-Muller on two derived uniforms).
inline double HashToNormal(uint64_t h) {
  const double u1 = HashToUnit(SplitMix64(h)) + 1e-300;
  const double u2 = HashToUnit(SplitMix64(h ^ 0xD1B54A32D192ED03ull));
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

// Smooth value noise in [-1, 1], C1 continuous, lattice spacing 1.
float ValueNoise3(float x, float y, float z, uint32_t seed);
// Fractal sum of `octaves` value-noise octaves (lacunarity 2, gain 0.5),
// normalised to about [-1, 1].
float Fbm3(float x, float y, float z, int octaves, uint32_t seed);
// Worley (cellular) noise: distance to the nearest and second-nearest
// feature point (one per unit cell), and a hash id of the nearest cell.
struct Worley {
  float f1, f2;
  uint32_t id;
};
Worley Worley3(float x, float y, float z, uint32_t seed);

}  // namespace treemorph::synth
