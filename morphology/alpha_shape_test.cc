#include "morphology/alpha_shape.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <random>

namespace treemorph {
namespace {

// N nearly uniform points on a sphere (Fibonacci lattice).
std::vector<Eigen::Vector3d> FibonacciSphere(int n, double radius,
                                             const Eigen::Vector3d& center) {
  std::vector<Eigen::Vector3d> points;
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - (i + 0.5) * 2.0 / n;
    const double r = std::sqrt(1.0 - z * z);
    const double phi = golden * i;
    points.push_back(center + radius * Eigen::Vector3d(r * std::cos(phi),
                                                       r * std::sin(phi), z));
  }
  return points;
}

// Regular grid of the solid box [lo, hi] with spacing h (corners included).
std::vector<Eigen::Vector3d> BoxGrid(const Eigen::Vector3d& lo,
                                     const Eigen::Vector3d& hi, double h) {
  std::vector<Eigen::Vector3d> points;
  const Eigen::Vector3i n = ((hi - lo) / h).array().round().cast<int>();
  for (int i = 0; i <= n.x(); ++i)
    for (int j = 0; j <= n.y(); ++j)
      for (int k = 0; k <= n.z(); ++k)
        points.push_back(lo + Eigen::Vector3d(i * (hi.x() - lo.x()) / n.x(),
                                              j * (hi.y() - lo.y()) / n.y(),
                                              k * (hi.z() - lo.z()) / n.z()));
  return points;
}

// Jittered solid-ball samples (one per grid cell of size h inside the ball).
void AddSolidBall(double radius, const Eigen::Vector3d& center, double h,
                  std::mt19937_64* rng, std::vector<Eigen::Vector3d>* out) {
  std::uniform_real_distribution<double> u(-0.3 * h, 0.3 * h);
  const int n = static_cast<int>(std::ceil(radius / h));
  for (int i = -n; i <= n; ++i)
    for (int j = -n; j <= n; ++j)
      for (int k = -n; k <= n; ++k) {
        Eigen::Vector3d p(i * h + u(*rng), j * h + u(*rng), k * h + u(*rng));
        if (p.norm() < radius - 0.5 * h) out->push_back(center + p);
      }
}

TEST(AlphaShapeTest, RadiusMapsToSquaredCgalAlpha) {
  EXPECT_DOUBLE_EQ(CgalAlphaFromRadius(0.8), 0.64);
  EXPECT_DOUBLE_EQ(CgalAlphaFromRadius(0.0), 0.0);
}

// Two solid boxes with parallel faces a gap d = 1.6 m apart: the alpha shape
// joins them iff the alpha radius exceeds d / 2 = 0.8 m (plus the term of
// the grid spacing h: the bridging cells have circumradius
// sqrt(d^2 / 4 + h^2 / 2) = 0.8031 m). So the paper's 0.8 m radius is CGAL
// alpha 0.64 m^2: at radius 0.78 m (alpha 0.608) the boxes stay apart, at
// 0.83 m (alpha 0.689) they are one solid. Had the radius been passed to
// CGAL unsquared (0.78 read as radius 0.883), they would join at 0.78.
TEST(AlphaShapeTest, TwoClustersJoinIffRadiusExceedsHalfTheGap) {
  const double h = 0.1, d = 1.6;
  std::vector<Eigen::Vector3d> points = BoxGrid({0, 0, 0}, {1.0, 1.0, 0.5}, h);
  const auto second = BoxGrid({0, 0, 0.5 + d}, {1.0, 1.0, 1.0 + d}, h);
  points.insert(points.end(), second.begin(), second.end());
  const AlphaShape shape(points);
  ASSERT_TRUE(shape.is_solid());
  const AlphaShapeTopology apart = shape.Topology(0.78);
  EXPECT_EQ(apart.num_components, 2);
  EXPECT_NEAR(apart.volume_m3, 2 * 0.5, 1e-9);
  const AlphaShapeTopology joined = shape.Topology(0.83);
  EXPECT_EQ(joined.num_components, 1);
  EXPECT_NEAR(joined.volume_m3, 1.0 * 1.0 * (1.0 + d), 1e-9);
  EXPECT_EQ(joined.num_voids, 0);
}

TEST(AlphaShapeTest, BoxVolumesAreExactOnAGrid) {
  const double h = 0.05;
  const auto points = BoxGrid({-0.3, 0.1, 1.0}, {0.4, 0.5, 1.6}, h);
  const AlphaShape shape(points);
  const double truth = 0.7 * 0.4 * 0.6;
  EXPECT_NEAR(shape.ConvexHullVolume(), truth, 1e-9);
  // Grid cells have circumradius sqrt(3) / 2 h; above it the box is solid.
  EXPECT_NEAR(shape.Volume(0.9 * h), truth, 1e-9);
  // Below h / 2 no cell survives.
  EXPECT_EQ(shape.Volume(0.45 * h), 0.0);
  const TriangleMesh alpha_mesh = shape.BoundaryMesh(0.9 * h);
  EXPECT_NEAR(alpha_mesh.SignedVolume(), truth, 1e-9);
  EXPECT_NEAR(alpha_mesh.Area(), 2 * (0.7 * 0.4 + 0.7 * 0.6 + 0.4 * 0.6), 1e-9);
  const TriangleMesh hull_mesh = shape.ConvexHullMesh();
  EXPECT_NEAR(hull_mesh.SignedVolume(), truth, 1e-9);
  // Only the box's 8 corners... and the other face points are on the hull's
  // planar faces; every triangle is outward (positive signed volume above).
  for (const Eigen::Vector3i& t : hull_mesh.triangles) {
    const Eigen::Vector3d n =
        (hull_mesh.vertices[t[1]] - hull_mesh.vertices[t[0]])
            .cross(hull_mesh.vertices[t[2]] - hull_mesh.vertices[t[0]]);
    const Eigen::Vector3d c =
        (hull_mesh.vertices[t[0]] + hull_mesh.vertices[t[1]] +
         hull_mesh.vertices[t[2]]) /
        3.0;
    EXPECT_GT(n.dot(c - Eigen::Vector3d(0.05, 0.3, 1.3)), 0.0);
  }
}

// The hull of N Fibonacci points on a sphere of radius R is an inscribed
// polytope of 2N nearly equilateral triangles of area 2 pi R^2 / N and
// circumradius rho (rho^2 = a^2 / 3 = 8 pi R^2 / (3 sqrt(3) N)). Below a
// triangle the sphere's cap has depth (rho^2 - r^2) / (2 R); the mean of r^2
// over an equilateral triangle is rho^2 / 4, so the mean depth is
// 3 rho^2 / (8 R) and the volume deficit 3 x depth / R = 9 rho^2 / (8 R^2)
// = sqrt(3) pi / N = 5.44 / N of the sphere (the O(h^2) term, h^2 ~ 1 / N).
TEST(AlphaShapeTest, SphereHullDeficitFollowsTheSamplingDensity) {
  const double radius = 0.7;
  for (int n : {2000, 8000}) {
    const AlphaShape shape(FibonacciSphere(n, radius, {1, 2, 3}));
    const double sphere = 4.0 / 3.0 * M_PI * std::pow(radius, 3);
    const double deficit = 1.0 - shape.ConvexHullVolume() / sphere;
    const double expected = std::sqrt(3.0) * M_PI / n;
    EXPECT_GT(deficit, 0.0) << n;
    EXPECT_NEAR(deficit, expected, 0.15 * expected) << n;
    // The hull mesh encloses the same volume.
    EXPECT_NEAR(shape.ConvexHullMesh().SignedVolume(), shape.ConvexHullVolume(),
                1e-9);
  }
}

// A thick spherical shell (outer radius R, inner R - 0.15) sampled densely
// encloses a cavity: at a radius of a few spacings the alpha shape is one
// solid with one void; filling the cavity with samples removes it and the
// volume is the ball's. (Points only ON a sphere are cospherical: every
// Delaunay cell then has the sphere itself as circumsphere, so the shell
// needs thickness.)
TEST(AlphaShapeTest, ThickShellHasAVoidFilledBallHasNone) {
  std::mt19937_64 rng(7);
  const double radius = 0.5, h = 0.04;
  std::vector<Eigen::Vector3d> solid;
  AddSolidBall(radius, {0, 0, 0}, h, &rng, &solid);
  std::vector<Eigen::Vector3d> points =
      FibonacciSphere(6000, radius, {0, 0, 0});
  std::vector<Eigen::Vector3d> core;
  for (const Eigen::Vector3d& p : solid) {
    (p.norm() > radius - 0.15 ? points : core).push_back(p);
  }
  const double ball = 4.0 / 3.0 * M_PI * std::pow(radius, 3);
  const double cavity = 4.0 / 3.0 * M_PI * std::pow(radius - 0.15, 3);
  const AlphaShape shell(points);
  const AlphaShapeTopology st = shell.Topology(2.5 * h);
  EXPECT_EQ(st.num_components, 1);
  EXPECT_EQ(st.num_voids, 1);
  // The void is the cavity up to the inner layer's jitter (~h/2 either way).
  EXPECT_GT(st.void_volume_m3, 0.7 * cavity);
  EXPECT_LT(st.void_volume_m3, 1.15 * cavity);
  EXPECT_NEAR(st.volume_m3 + st.void_volume_m3, ball, 0.01 * ball);

  points.insert(points.end(), core.begin(), core.end());
  const AlphaShape filled(points);
  const AlphaShapeTopology t = filled.Topology(2.5 * h);
  EXPECT_EQ(t.num_components, 1);
  EXPECT_EQ(t.num_voids, 0);
  EXPECT_GT(t.point_coverage, 0.999);
  // The surface sampling deficit (6000 points: 0.06%) and the bridging of
  // the boundary cells stay well below 1%.
  EXPECT_NEAR(t.volume_m3, ball, 0.01 * ball);
  EXPECT_LE(t.volume_m3, filled.ConvexHullVolume() + 1e-12);
}

// Union of two overlapping balls: the alpha shape keeps the concave waist,
// the convex hull fills it (hull of two equal balls of radius R whose
// centres are D apart: 4/3 pi R^3 + pi R^2 D).
TEST(AlphaShapeTest, UnionOfBallsAgainstHull) {
  std::mt19937_64 rng(11);
  const double radius = 0.4, gap = 0.6, h = 0.04;
  const Eigen::Vector3d c1(0, 0, 0), c2(gap, 0, 0);
  std::vector<Eigen::Vector3d> points;
  for (const Eigen::Vector3d& p : FibonacciSphere(8000, radius, c1))
    if ((p - c2).norm() >= radius) points.push_back(p);
  for (const Eigen::Vector3d& p : FibonacciSphere(8000, radius, c2))
    if ((p - c1).norm() >= radius) points.push_back(p);
  AddSolidBall(radius, c1, h, &rng, &points);
  AddSolidBall(radius, c2, h, &rng, &points);
  const AlphaShape shape(points);
  // Union volume: two balls minus the lens (cap height R - D / 2 each).
  const double cap_h = radius - gap / 2;
  const double lens = 2.0 * M_PI * cap_h * cap_h * (3 * radius - cap_h) / 3.0;
  const double ball = 4.0 / 3.0 * M_PI * std::pow(radius, 3);
  const double union_volume = 2 * ball - lens;
  const double hull_volume = ball + M_PI * radius * radius * gap;
  const AlphaShapeTopology t = shape.Topology(2.5 * h);
  EXPECT_EQ(t.num_voids, 0);
  EXPECT_EQ(t.num_components, 1);
  // The alpha ball of radius r fills the concave crease a little: a wedge of
  // cross-section r^2 (cot(phi) - (pi/2 - phi)) = 0.29 r^2 (phi = 41 deg,
  // the crease's half-opening) along the crease circle: 0.9% here.
  EXPECT_NEAR(t.volume_m3, union_volume, 0.015 * union_volume);
  EXPECT_NEAR(shape.ConvexHullVolume(), hull_volume, 0.005 * hull_volume);
  EXPECT_LT(t.volume_m3, 0.97 * shape.ConvexHullVolume());
}

TEST(AlphaShapeTest, VolumeIsMonotoneAndConvergesToTheHull) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g(0.0, 0.3);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 3000; ++i) points.emplace_back(g(rng), g(rng), g(rng));
  const AlphaShape shape(points);
  double previous = 0.0;
  for (double r = 0.01; r < 5.0; r *= 1.2) {
    const double v = shape.Volume(r);
    EXPECT_GE(v, previous);
    EXPECT_NEAR(v, shape.Topology(r).volume_m3, 1e-9 * (1 + v));
    previous = v;
  }
  EXPECT_DOUBLE_EQ(shape.Volume(std::sqrt(shape.MaxCellAlpha())),
                   shape.ConvexHullVolume());
  EXPECT_EQ(shape.ShapePointIndices(1e3).size() > 0, true);
}

TEST(AlphaShapeTest, DegenerateInputsHaveNoVolume) {
  EXPECT_FALSE(AlphaShape({}).is_solid());
  EXPECT_FALSE(AlphaShape({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}).is_solid());
  const AlphaShape flat(
      {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}, {2, 3, 0}});
  EXPECT_FALSE(flat.is_solid());
  EXPECT_EQ(flat.ConvexHullVolume(), 0.0);
  EXPECT_EQ(flat.Volume(10.0), 0.0);
  EXPECT_TRUE(flat.ConvexHullMesh().triangles.empty());
}

// Timing guard: a canopy-sized cloud (100k points) in a few seconds.
TEST(AlphaShapeTest, HundredThousandPointsInSeconds) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g(0.0, 0.5);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 100000; ++i) points.emplace_back(g(rng), g(rng), g(rng));
  const auto start = std::chrono::steady_clock::now();
  const AlphaShape shape(points);
  const AlphaShapeTopology t = shape.Topology(0.8);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  EXPECT_GT(t.volume_m3, 0.0);
  EXPECT_LT(seconds, 60.0);  // measured 11 s at a load average of 20
  std::printf("100k points: %.2f s, %zu cells\n", seconds, shape.num_cells());
}

}  // namespace
}  // namespace treemorph
