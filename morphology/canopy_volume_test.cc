#include "morphology/canopy_volume.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include "tests/test_support.h"

namespace treemorph {
namespace {

using test::FibonacciSphere;

// A "hollow-ish canopy": a dense foliage layer (a 10 cm thick shell of
// jittered samples with its outer surface sampled) around a sparse interior
// (branches, 11 cm spacing). Small radii leave the inside hollow (a void);
// the automatic radius is the smallest without voids, and then the volume is
// the crown's.
TEST(CanopyVolumeTest, AutomaticAlphaHasNoInteriorVoids) {
  std::mt19937_64 rng(21);
  const double radius = 0.6, h = 0.03;
  const Eigen::Vector3d center(0, 0, 1.5);
  std::vector<Eigen::Vector3d> points = FibonacciSphere(8000, radius, center);
  std::uniform_real_distribution<double> jitter(-0.3 * h, 0.3 * h);
  const int n = static_cast<int>(radius / h);
  for (int i = -n; i <= n; ++i)
    for (int j = -n; j <= n; ++j)
      for (int k = -n; k <= n; ++k) {
        const Eigen::Vector3d p(i * h + jitter(rng), j * h + jitter(rng),
                                k * h + jitter(rng));
        if (p.norm() > radius - 0.1 && p.norm() < radius - 0.5 * h)
          points.push_back(center + p);
      }
  std::uniform_real_distribution<double> u(-radius, radius);
  for (int made = 0; made < 300;) {
    const Eigen::Vector3d p(u(rng), u(rng), u(rng));
    if (p.norm() < radius - 0.12) {
      points.push_back(center + p);
      ++made;
    }
  }
  const AlphaShape shape(points);
  AlphaSelectionOptions options;
  options.max_void_fraction = 0.0;  // strictly no holes
  const AlphaSelection s = SelectAlphaRadius(shape, options);
  ASSERT_TRUE(s.radius_m.has_value()) << s.status;
  EXPECT_EQ(s.status, "ok");
  EXPECT_EQ(s.topology.num_voids, 0);
  EXPECT_EQ(s.topology.num_components, 1);
  EXPECT_TRUE(IsHoleFreeSolid(shape.Topology(*s.radius_m), options));
  const double ball = 4.0 / 3.0 * M_PI * std::pow(radius, 3);
  EXPECT_NEAR(s.topology.volume_m3, ball, 0.02 * ball);
  // Minimality: 10% below the chosen radius the shape has holes (or is not
  // one covering solid).
  EXPECT_FALSE(IsHoleFreeSolid(shape.Topology(0.9 * *s.radius_m), options));
  // A radius of ~2 foliage spacings leaves the inside hollow.
  const AlphaShapeTopology small = shape.Topology(2 * h);
  EXPECT_GT(small.num_voids, 0);
  EXPECT_GT(small.void_volume_m3, 0.1 * ball);
  std::printf("automatic radius %.3f m, volume %.4f (ball %.4f)\n", *s.radius_m,
              s.topology.volume_m3, ball);
}

TEST(CanopyVolumeTest, FixedAlphaIsTakenAsIs) {
  const AlphaShape shape(FibonacciSphere(500, 0.5, {0, 0, 0}));
  AlphaSelectionOptions options;
  options.fixed_radius_m = 0.8;
  const AlphaSelection s = SelectAlphaRadius(shape, options);
  ASSERT_TRUE(s.radius_m);
  EXPECT_EQ(*s.radius_m, 0.8);
  EXPECT_EQ(s.status, "fixed");
  EXPECT_DOUBLE_EQ(s.topology.volume_m3, shape.Volume(0.8));
}

TEST(CanopyVolumeTest, CurveIsMonotoneAndEndsAtTheHull) {
  std::mt19937_64 rng(4);
  std::normal_distribution<double> g(0, 0.4);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 4000; ++i)
    points.emplace_back(g(rng), 0.5 * g(rng), g(rng));
  const AlphaShape shape(points);
  AlphaCurveOptions options;
  options.min_radius_m = 0.02;
  options.max_radius_m = 50.0;
  options.num_steps = 30;
  const auto curve = VolumeCurve(shape, options);
  ASSERT_EQ(curve.size(), 30u);
  EXPECT_NEAR(curve.front().radius_m, 0.02, 1e-12);
  EXPECT_NEAR(curve.back().radius_m, 50.0, 1e-9);
  for (size_t i = 1; i < curve.size(); ++i) {
    EXPECT_GT(curve[i].radius_m, curve[i - 1].radius_m);
    EXPECT_GE(curve[i].volume_m3, curve[i - 1].volume_m3);
  }
  // Converges to the hull (the last hull slivers have huge circumradii;
  // from sqrt(MaxCellAlpha()) on it is the hull exactly).
  EXPECT_NEAR(curve.back().volume_m3, shape.ConvexHullVolume(),
              1e-3 * shape.ConvexHullVolume());
  EXPECT_DOUBLE_EQ(shape.Volume(std::sqrt(shape.MaxCellAlpha())),
                   shape.ConvexHullVolume());
  EXPECT_LT(curve.front().volume_m3, 0.5 * shape.ConvexHullVolume());
  options.log_spacing = false;
  options.num_steps = 3;
  const auto radii = options.Radii();
  EXPECT_NEAR(radii[1], 25.01, 1e-12);
}

// Cylinder model on a sampled solid cylinder of diameter D and height H
// standing on a tilted ground: it returns D, H and pi/4 D^2 H.
TEST(CanopyVolumeTest, CylinderModelOfAKnownCylinder) {
  const double d = 1.2, h = 1.5;
  const Eigen::Vector3d up = Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitY()) *
                             Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d along =
      (Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitX().dot(up) * up)
          .normalized();
  const Eigen::Vector3d across = up.cross(along);
  std::vector<Eigen::Vector3d> points;
  const Eigen::Vector3d origin(3, 4, 5);
  for (int k = 0; k <= 30; ++k) {
    for (int i = 0; i < 360; ++i) {
      const double a = 2 * M_PI * i / 360;
      points.push_back(origin + k * h / 30 * up +
                       d / 2 * (std::cos(a) * along + std::sin(a) * across));
    }
  }
  const CylinderModel m = MeasureCylinderModel(points, up, along);
  EXPECT_NEAR(m.diameter_m, d, 1e-9);
  EXPECT_NEAR(m.height_m, h, 1e-9);
  EXPECT_NEAR(m.volume_m3, M_PI / 4 * d * d * h, 1e-9);
  // Widths along / across of an elliptic section.
  std::vector<Eigen::Vector3d> ellipse;
  for (int i = 0; i < 360; ++i) {
    const double a = 2 * M_PI * i / 360;
    ellipse.push_back(origin + 0.8 * std::cos(a) * along +
                      0.3 * std::sin(a) * across);
  }
  const CanopyWidth w = MeasureCanopyWidth(ellipse, up, along);
  EXPECT_NEAR(w.along_m, 1.6, 1e-9);
  EXPECT_NEAR(w.across_m, 0.6, 1e-4);
  // A ball of diameter D: the cylinder model is 1.5 x its volume.
  const auto ball = FibonacciSphere(20000, 0.5, {0, 0, 0});
  const CylinderModel mb = MeasureCylinderModel(ball, Eigen::Vector3d::UnitZ(),
                                                Eigen::Vector3d::UnitX());
  EXPECT_NEAR(mb.volume_m3 / (4.0 / 3.0 * M_PI * 0.125), 1.5, 0.01);
}

TEST(CanopyVolumeTest, RobustWidthIgnoresAStrayPoint) {
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i <= 1000; ++i) points.emplace_back(i / 1000.0, 0.0, 0.0);
  points.emplace_back(5.0, 0.0, 0.0);
  CanopyWidthOptions robust;
  robust.lower_percentile = 1.0;
  EXPECT_NEAR(MeasureCanopyWidth(points, {0, 0, 1}, {1, 0, 0}).along_m, 5.0,
              1e-12);
  EXPECT_NEAR(MeasureCanopyWidth(points, {0, 0, 1}, {1, 0, 0}, robust).along_m,
              0.98, 0.01);
}

// Canopy base: a thin trunk (radius 3 cm) up to 0.8 m, a crown above, and
// weeds near the ground far from the trunk: the base is at the crown.
TEST(CanopyVolumeTest, CanopyBaseAboveTrunkAndWeeds) {
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(0, 1);
  Plane ground;
  ground.point = {0, 0, 0.2};
  ground.normal = {0, 0, 1};
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 2000; ++i) {
    const double a = 2 * M_PI * u(rng);
    points.emplace_back(0.03 * std::cos(a), 0.03 * std::sin(a),
                        0.2 + 0.8 * u(rng));
  }
  for (int i = 0; i < 3000; ++i) {
    Eigen::Vector3d p(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
    if (p.norm() < 0.5) points.push_back(p + Eigen::Vector3d(0, 0, 0.2 + 1.3));
  }
  for (int i = 0; i < 300; ++i) {
    points.emplace_back(0.4 + 0.3 * u(rng), 0.3 * u(rng), 0.2 + 0.25 * u(rng));
  }
  const auto base = DetectCanopyBase(points, ground, {0, 0, 0.5}, {0, 0, 1});
  ASSERT_TRUE(base);
  // The crown's lowest off-trunk points are at 1.3 - 0.5 + a few cm.
  EXPECT_GT(*base, 0.7);
  EXPECT_LT(*base, 0.95);
  // A few stray points 30 cm above the crown's top (a wire, a neighbour's
  // leaf) do not move the base up to them.
  for (int i = 0; i < 40; ++i) {
    points.emplace_back(0.2 + 0.1 * u(rng), 0.1 * u(rng), 0.2 + 2.1 + 0.05 * u(rng));
  }
  const auto with_strays =
      DetectCanopyBase(points, ground, {0, 0, 0.5}, {0, 0, 1});
  ASSERT_TRUE(with_strays);
  EXPECT_EQ(*with_strays, *base);
  CanopyBaseOptions first_run;
  first_run.min_run_share = 0;  // the walk from the very top (before)
  EXPECT_GT(*DetectCanopyBase(points, ground, {0, 0, 0.5}, {0, 0, 1}, first_run),
            2.0);
}

// Bare scaffold branches (bark coloured) spread from the trunk at 0.9-1.05 m
// under a green crown that starts at 1.05 m: with the colours the base is
// at the leaves, without them (or for a leafless tree) at the branches.
TEST(CanopyVolumeTest, CanopyBaseAtTheFoliageNotTheBareBranches) {
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(0, 1);
  Plane ground;
  ground.point = {0, 0, 0};
  ground.normal = {0, 0, 1};
  std::vector<Eigen::Vector3d> points;
  std::vector<std::array<uint8_t, 3>> colors;
  const std::array<uint8_t, 3> bark = {92, 84, 70}, leaf = {60, 95, 45};
  for (int i = 0; i < 1500; ++i) {  // trunk, radius 3 cm
    const double a = 2 * M_PI * u(rng);
    points.emplace_back(0.03 * std::cos(a), 0.03 * std::sin(a), 1.05 * u(rng));
    colors.push_back(bark);
  }
  for (int b = 0; b < 4; ++b) {  // four branches rising 0.9 -> 1.05 m
    const double a = M_PI / 2 * b + 0.3;
    for (int i = 0; i < 150; ++i) {
      const double t = u(rng);
      points.emplace_back(0.45 * t * std::cos(a), 0.45 * t * std::sin(a),
                          0.9 + 0.15 * t);
      colors.push_back(bark);
    }
  }
  for (int i = 0; i < 6000; ++i) {  // crown: a half ellipsoid above 1.05 m
    Eigen::Vector3d p(2 * u(rng) - 1, 2 * u(rng) - 1, u(rng));
    if (p.norm() > 1) continue;
    points.push_back(Eigen::Vector3d(0.45 * p.x(), 0.45 * p.y(),
                                     1.05 + 0.8 * p.z()));
    colors.push_back(leaf);
  }
  const Eigen::Vector3d trunk_point(0, 0, 0.5), axis(0, 0, 1);
  const auto with = DetectCanopyBase(points, ground, trunk_point, axis, {}, &colors);
  const auto without = DetectCanopyBase(points, ground, trunk_point, axis);
  ASSERT_TRUE(with && without);
  EXPECT_NEAR(*with, 1.05, 0.051);
  EXPECT_NEAR(*without, 0.9, 0.051);
  CanopyBaseOptions off;
  off.use_foliage_colour = false;
  EXPECT_EQ(*DetectCanopyBase(points, ground, trunk_point, axis, off, &colors),
            *without);
  // Leafless: every point bark coloured, sliced without the colour test.
  std::vector<std::array<uint8_t, 3>> leafless(points.size(), bark);
  EXPECT_EQ(*DetectCanopyBase(points, ground, trunk_point, axis, {}, &leafless),
            *without);
  EXPECT_DOUBLE_EQ(ExcessGreen(leaf), 85.0 / 200);
  EXPECT_DOUBLE_EQ(ExcessGreen(bark), 6.0 / 246);
  EXPECT_EQ(ExcessGreen({0, 0, 0}), 0);
  colors.pop_back();
  EXPECT_THROW(DetectCanopyBase(points, ground, trunk_point, axis, {}, &colors),
               std::invalid_argument);
}

TEST(CanopyVolumeTest, OptionsAreChecked) {
  AlphaCurveOptions c;
  c.min_radius_m = 0;
  EXPECT_THROW(c.Check(), std::invalid_argument);
  AlphaSelectionOptions s;
  s.max_void_fraction = 1.5;
  test::ExpectInvalidArgumentNaming([&] { s.Check(); }, "max_void_fraction");
  CanopyWidthOptions w;
  w.lower_percentile = 60;
  EXPECT_THROW(w.Check(), std::invalid_argument);
  CanopyBaseOptions b;
  b.max_gap_m = 0.01;
  EXPECT_THROW(b.Check(), std::invalid_argument);
  CanopyBaseOptions f;
  f.foliage_min_share = 1.5;
  test::ExpectInvalidArgumentNaming([&] { f.Check(); }, "foliage_min_share");
}

}  // namespace
}  // namespace treemorph
