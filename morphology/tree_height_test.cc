#include "morphology/tree_height.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <random>

#include "morphology/measure_trees.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

// Ground tilted 5 degrees about the row direction.
Plane TiltedGround(const Eigen::Vector3d& point) {
  Plane g;
  g.point = point;
  g.normal = Eigen::AngleAxisd(5.0 * M_PI / 180.0, Eigen::Vector3d::UnitX()) *
             Eigen::Vector3d::UnitZ();
  return g;
}

// A tree whose trunk axis is the ground normal through the origin.
TreeInput UprightTree(const Plane& ground) {
  TreeInput tree;
  tree.seed.id = "T-01";
  tree.seed.trunk_point = 0.3 * ground.normal;
  tree.seed.trunk_axis = ground.normal;
  tree.seed.ground = ground;
  return tree;
}

// Exact points: no noise to smooth (smoothed, a ball's top comes 0.55 mm
// lower, the sphere's shrinkage of about r^2 / (4 R)); a fixed 15 cm alpha.
MeasureOptions ExactPointOptions() {
  MeasureOptions options;
  options.alpha.fixed_radius_m = 0.15;
  options.surface_smoothing_radius_m = 0;
  return options;
}

TEST(TreeHeightTest, MaximumOverATiltedGround) {
  const Plane ground = TiltedGround({1, 2, 0.3});
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  const Eigen::Vector3d n = ground.normal;
  const Eigen::Vector3d e1 = Eigen::Vector3d::UnitX();
  const Eigen::Vector3d e2 = n.cross(e1);
  std::vector<Eigen::Vector3d> points;
  // Points at heights in [0.5, 2.0) above the plane, and one at exactly 2.3.
  for (int i = 0; i < 5000; ++i) {
    const double h = 0.5 + 0.75 * (u(rng) + 1);
    points.push_back(ground.point + u(rng) * e1 + u(rng) * e2 +
                     std::min(h, 1.9999) * n);
  }
  const Eigen::Vector3d top = ground.point + 0.3 * e1 - 0.2 * e2 + 2.3 * n;
  points.push_back(top);
  const auto h = MeasureTreeHeight(points, ground);
  ASSERT_TRUE(h);
  EXPECT_NEAR(h->height_m, 2.3, 1e-12);
  EXPECT_NEAR((h->top_point - top).norm(), 0.0, 1e-12);
  // Measured along world z instead, the height would differ by the tilt.
  EXPECT_GT(std::abs((top - ground.point).z() - 2.3), 0.01);
  // The robust percentile ignores the single stray top point.
  TreeHeightOptions robust;
  robust.top_percentile = 99.9;
  const auto hr = MeasureTreeHeight(points, ground, robust);
  EXPECT_LT(hr->height_m, 2.0);
  EXPECT_GT(hr->height_m, 1.99);
  EXPECT_FALSE(MeasureTreeHeight({}, ground));
  robust.top_percentile = 0;
  EXPECT_THROW(robust.Check(), std::invalid_argument);
}

// A whole tree through MeasureTree: a crown sampled as a Fibonacci sphere
// (radius 0.5, centre 1.6 m above a 5-degree ground along its normal) with a
// solid inside, a trunk below: the height is the crown top, exact to the
// sampling (the lattice's top point is at R (1 - 1/N) from the centre).
TEST(TreeHeightTest, TreeOnATiltedGroundThroughTheAlphaShape) {
  const Plane ground = TiltedGround({0, 0, 0});
  const Eigen::Vector3d n = ground.normal;
  const Eigen::Vector3d e1 = Eigen::Vector3d::UnitX();
  const Eigen::Vector3d e2 = n.cross(e1);
  const Eigen::Vector3d center = 1.6 * n;
  const double radius = 0.5;
  const int num = 4000;
  std::vector<Eigen::Vector3d> points;
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  double top_height = 0;
  for (int i = 0; i < num; ++i) {
    const double z = 1.0 - (i + 0.5) * 2.0 / num;
    const double r = std::sqrt(1.0 - z * z);
    const Eigen::Vector3d p =
        center + radius * (r * std::cos(golden * i) * e1 +
                           r * std::sin(golden * i) * e2 + z * n);
    top_height = std::max(top_height, ground.SignedDistance(p));
    points.push_back(p);
  }
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(-1, 1);
  while (points.size() < num + 1500) {
    const Eigen::Vector3d q(u(rng), u(rng), u(rng));
    if (q.norm() < 0.9) points.push_back(center + radius * q);
  }
  for (int i = 0; i < 400; ++i) {  // trunk, radius 3 cm, to 1.0 m
    const double a = M_PI * (u(rng) + 1);
    points.push_back(0.03 * (std::cos(a) * e1 + std::sin(a) * e2) +
                     0.5 * (u(rng) + 1) * 1.0 * n);
  }
  const TreeInput tree = UprightTree(ground);
  const MeasureOptions options = ExactPointOptions();
  const TreeMeasurement m = MeasureTree(points, tree, ground, e1, options);
  ASSERT_EQ(m.status, "ok");
  ASSERT_TRUE(m.tree_height_m);
  EXPECT_NEAR(*m.tree_height_m, top_height, 1e-9);
  EXPECT_NEAR(*m.tree_height_m, 1.6 + radius, radius / num + 1e-9);
  // Canopy base found above the trunk: the crown starts 1.1 m up.
  ASSERT_TRUE(m.canopy_base_height_m);
  EXPECT_GT(*m.canopy_base_height_m, 1.0);
  EXPECT_LT(*m.canopy_base_height_m, 1.2);
  // The crown volume: the ball (minus the hull deficit and the cap below the
  // canopy base cut, 1 - 2 %).
  const double ball = 4.0 / 3.0 * M_PI * std::pow(radius, 3);
  EXPECT_NEAR(*m.canopy_volume_alpha_m3, ball, 0.03 * ball);
  EXPECT_NEAR(*m.canopy_volume_convex_hull_m3, ball, 0.03 * ball);
  EXPECT_GT(*m.canopy_volume_cylinder_m3, 1.4 * ball);
}

// The two sides' frames offset vertically by 4 cm (as Eq. (9) leaves them
// inside the trunk slab): the back half of the tree -- crown, trunk and its
// ground -- sits 4 cm above the front half. The mean of the two grounds is
// then 2 cm above the front's and 2 cm below the back's, the highest point
// (a back one) over it is 2 cm too high, and the crown's halves do not
// meet. Registered at the ground, the halves coincide again: the height is
// the true one and the hull the ball's.
// A ball crown (radius 0.5 m at 1.6 m) on a trunk, seen by two sides whose
// frames are offset vertically: the back half (y >= 0: the front camera is
// at -y) sits `offset` higher. Surface points within `overlap_m` of y = 0
// are seen by both sides (once each, each in its own frame).
struct TwoSidedBall {
  std::vector<Eigen::Vector3d> points;
  std::vector<int8_t> sides;
  double top = 0;  // true height of the highest surface point
};
TwoSidedBall MakeTwoSidedBall(double offset, double overlap_m) {
  const Eigen::Vector3d n = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d center = 1.6 * n;
  const double radius = 0.5;
  TwoSidedBall b;
  auto add = [&](Eigen::Vector3d p, int8_t side) {
    if (side == 1) p += offset * n;
    b.points.push_back(p);
    b.sides.push_back(side);
  };
  auto add_seen = [&](const Eigen::Vector3d& p, double overlap) {
    if (p.y() < overlap) add(p, 0);
    if (p.y() >= -overlap) add(p, 1);
  };
  for (const Eigen::Vector3d& p : test::FibonacciSphere(4000, radius, center)) {
    b.top = std::max(b.top, p.z());
    add_seen(p, overlap_m);
  }
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int k = 0; k < 1500;) {
    const Eigen::Vector3d q(u(rng), u(rng), u(rng));
    if (q.norm() >= 0.9) continue;
    add_seen(center + radius * q, 0.0);
    ++k;
  }
  for (int i = 0; i < 400; ++i) {  // trunk, radius 3 cm, to 1.0 m
    const double a = M_PI * (u(rng) + 1);
    add_seen(Eigen::Vector3d(0.03 * std::cos(a), 0.03 * std::sin(a),
                             0.5 * (u(rng) + 1)),
             0.0);
  }
  return b;
}

TEST(TreeHeightTest, SidesRegisteredAtTheGroundBeforeMeasuring) {
  const double offset = 0.04, radius = 0.5;
  const Eigen::Vector3d n = Eigen::Vector3d::UnitZ();
  TwoSidedBall ball_points = MakeTwoSidedBall(offset, 0.0);
  std::vector<Eigen::Vector3d>& points = ball_points.points;
  std::vector<int8_t>& sides = ball_points.sides;
  const double top = ball_points.top;
  Plane front_ground, back_ground, mean_ground;
  front_ground.normal = back_ground.normal = mean_ground.normal = n;
  front_ground.point = Eigen::Vector3d::Zero();
  back_ground.point = offset * n;
  mean_ground.point = 0.5 * offset * n;
  TreeInput tree = UprightTree(mean_ground);
  tree.ground_front = front_ground;
  tree.ground_back = back_ground;
  MeasureOptions options = ExactPointOptions();
  const TreeMeasurement m = MeasureTree(points, tree, mean_ground,
                                        Eigen::Vector3d::UnitX(), options,
                                        nullptr, nullptr, &sides);
  ASSERT_EQ(m.status, "ok");
  ASSERT_TRUE(m.tree_height_m && m.side_offset_m);
  EXPECT_TRUE(m.sides_registered);
  EXPECT_NEAR(*m.side_offset_m, offset, 1e-9);
  EXPECT_NEAR(*m.tree_height_m, top, 1e-9);
  const double ball = 4.0 / 3.0 * M_PI * std::pow(radius, 3);
  EXPECT_NEAR(*m.canopy_volume_convex_hull_m3, ball, 0.03 * ball);
  // Without the sides, or with the registration off: the back's top over
  // the mean ground, and a hull stretched by the step between the halves
  // (0.6 % here: the halves meet in a vertical plane).
  const TreeMeasurement mixed = MeasureTree(
      points, tree, mean_ground, Eigen::Vector3d::UnitX(), options);
  ASSERT_TRUE(mixed.tree_height_m && mixed.canopy_volume_convex_hull_m3);
  EXPECT_FALSE(mixed.sides_registered);
  EXPECT_NEAR(*mixed.tree_height_m, top + 0.5 * offset, 1e-9);
  EXPECT_GT(*mixed.canopy_volume_convex_hull_m3,
            *m.canopy_volume_convex_hull_m3 + 0.004 * ball);
  options.side_registration = SideRegistration::kNone;
  const TreeMeasurement off =
      MeasureTree(points, tree, mean_ground, Eigen::Vector3d::UnitX(),
                  options, nullptr, nullptr, &sides);
  ASSERT_TRUE(off.tree_height_m);
  EXPECT_NEAR(*off.tree_height_m, top + 0.5 * offset, 1e-9);
  // An offset beyond max_side_offset_m is taken for a wrong ground.
  options.side_registration = SideRegistration::kGround;
  options.max_side_offset_m = 0.03;
  const TreeMeasurement wrong =
      MeasureTree(points, tree, mean_ground, Eigen::Vector3d::UnitX(),
                  options, nullptr, nullptr, &sides);
  EXPECT_FALSE(wrong.sides_registered);
  ASSERT_TRUE(wrong.side_offset_m);
  EXPECT_NEAR(*wrong.tree_height_m, top + 0.5 * offset, 1e-9);
  // A side count that does not match the points is an error.
  sides.pop_back();
  EXPECT_THROW(MeasureTree(points, tree, mean_ground, Eigen::Vector3d::UnitX(),
                           options, nullptr, nullptr, &sides),
               std::invalid_argument);
}

// Registered at the crown: the top surface within 15 cm of y = 0 is seen
// by both sides, and its offset between them is the frames' offset; no
// ground of either side is needed. Without a surface both see, nothing is
// moved.
TEST(TreeHeightTest, SidesRegisteredAtTheCrownTopBothSidesSee) {
  const double offset = 0.04;
  const Eigen::Vector3d n = Eigen::Vector3d::UnitZ();
  TwoSidedBall b = MakeTwoSidedBall(offset, 0.15);
  const std::optional<double> crown =
      CrownSideOffset(b.points, b.sides, n, 0.05, 20);
  ASSERT_TRUE(crown);
  EXPECT_NEAR(*crown, offset, 1e-9);
  Plane mean_ground;
  mean_ground.normal = n;
  mean_ground.point = 0.5 * offset * n;
  const TreeInput tree = UprightTree(mean_ground);
  MeasureOptions options = ExactPointOptions();
  options.side_registration = SideRegistration::kCrown;
  const TreeMeasurement m =
      MeasureTree(b.points, tree, mean_ground, Eigen::Vector3d::UnitX(),
                  options, nullptr, nullptr, &b.sides);
  ASSERT_EQ(m.status, "ok");
  EXPECT_TRUE(m.sides_registered);
  ASSERT_TRUE(m.side_offset_m && m.tree_height_m);
  EXPECT_NEAR(*m.side_offset_m, offset, 1e-9);
  EXPECT_NEAR(*m.tree_height_m, b.top, 1e-9);
  // Halves that share no cell: no offset, the points as they are.
  const TwoSidedBall apart = MakeTwoSidedBall(offset, 0.0);
  EXPECT_FALSE(CrownSideOffset(apart.points, apart.sides, n, 0.05, 20));
  const TreeMeasurement kept =
      MeasureTree(apart.points, tree, mean_ground, Eigen::Vector3d::UnitX(),
                  options, nullptr, nullptr, &apart.sides);
  EXPECT_FALSE(kept.sides_registered);
  ASSERT_TRUE(kept.tree_height_m);
  EXPECT_NEAR(*kept.tree_height_m, apart.top + 0.5 * offset, 1e-9);
  EXPECT_THROW(SideRegistrationFromName("both"), std::invalid_argument);
}

// A camera 4 m away looking horizontally at a ball of radius 0.5 (wide
// field of view): it faces the cap with cos(theta) > R / D, a share
// (1 - R / D) / 2 of the sphere's area.
// The canopy's volumes are of its foliage. A green ball crown (radius 0.5 m
// at 1.6 m) on a bark trunk, with a bare branch leaving the crown at 1.3 m
// and reaching 0.8 m from the axis (0.4 m beyond the crown there), and one
// leaf-coloured pixel at the branch's tip (a mixed pixel): the hull of every
// point above the canopy base takes in the branch; the foliage's hull does
// not, nor, once its specks are left out, the leaf-coloured tip (+7 % by
// itself: the cone from a point 1.7 R from the centre). A tree of bark
// colour alone keeps every point.
TEST(MeasureTreeTest, HullIsOfTheFoliageWithoutBareWoodOrSpecks) {
  const std::array<uint8_t, 3> bark = {92, 84, 70}, leaf = {60, 95, 45};
  const Eigen::Vector3d n = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d center = 1.6 * n;
  const double radius = 0.5;
  std::vector<Eigen::Vector3d> points =
      test::FibonacciSphere(4000, radius, center);
  std::vector<std::array<uint8_t, 3>> colors(points.size(), leaf);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int k = 0; k < 1500;) {
    const Eigen::Vector3d q(u(rng), u(rng), u(rng));
    if (q.norm() >= 0.9) continue;
    points.push_back(center + radius * q);
    colors.push_back(leaf);
    ++k;
  }
  for (int i = 0; i < 400; ++i) {  // trunk, radius 3 cm, to 1.0 m
    const double a = M_PI * (u(rng) + 1);
    points.emplace_back(0.03 * std::cos(a), 0.03 * std::sin(a),
                        0.5 * (u(rng) + 1));
    colors.push_back(bark);
  }
  for (int i = 0; i <= 200; ++i) {  // the branch at 1.3 m, axis to 0.8 m
    points.emplace_back(0.8 * i / 200.0, 0.01 * u(rng), 1.3 + 0.01 * u(rng));
    colors.push_back(bark);
  }
  points.emplace_back(0.8, 0.0, 1.3);  // its leaf-coloured tip
  colors.push_back(leaf);

  Plane flat;
  flat.point = Eigen::Vector3d::Zero();
  flat.normal = n;
  const TreeInput tree = UprightTree(flat);
  const double ball = 4.0 / 3.0 * M_PI * std::pow(radius, 3);
  const Eigen::Vector3d along = Eigen::Vector3d::UnitX();
  MeasureOptions options = ExactPointOptions();
  const TreeMeasurement m =
      MeasureTree(points, tree, flat, along, options, nullptr, &colors);
  ASSERT_EQ(m.status, "ok");
  EXPECT_NEAR(*m.canopy_volume_convex_hull_m3, ball, 0.01 * ball);
  EXPECT_EQ(m.num_wood_points, 201u);
  EXPECT_EQ(m.num_isolated_foliage_points, 1u);

  options.min_foliage_component_points = 0;  // specks kept
  const TreeMeasurement with_speck =
      MeasureTree(points, tree, flat, along, options, nullptr, &colors);
  EXPECT_GT(*with_speck.canopy_volume_convex_hull_m3, 1.05 * ball);
  EXPECT_EQ(with_speck.num_isolated_foliage_points, 0u);

  options = ExactPointOptions();
  options.canopy_foliage_only = false;
  const TreeMeasurement all =
      MeasureTree(points, tree, flat, along, options, nullptr, &colors);
  EXPECT_GT(*all.canopy_volume_convex_hull_m3, 1.05 * ball);
  EXPECT_EQ(all.num_wood_points, 0u);

  // Bark-coloured alone (no foliage colour at all): every point counts.
  const std::vector<std::array<uint8_t, 3>> leafless(points.size(), bark);
  const TreeMeasurement bare = MeasureTree(
      points, tree, flat, along, ExactPointOptions(), nullptr, &leafless);
  ASSERT_EQ(bare.status, "ok");
  EXPECT_NEAR(*bare.canopy_volume_convex_hull_m3,
              *all.canopy_volume_convex_hull_m3, 1e-12);

  options = ExactPointOptions();
  options.min_foliage_component_points = -1;
  EXPECT_THROW(options.Check(), std::invalid_argument);
}

TEST(TreeHeightTest, ObservedShareAndTopVisibility) {
  const Eigen::Vector3d center(0, 0, 1.5);
  const std::vector<Eigen::Vector3d> sphere =
      test::FibonacciSphere(6000, 0.5, center);
  const AlphaShape shape(sphere);
  const TriangleMesh hull = shape.ConvexHullMesh();
  // Camera at y = -4 looking along +y: x right, y down (= -z world), z fwd.
  ViewCamera cam;
  Eigen::Matrix3d world_from_cam;
  world_from_cam.col(0) = Eigen::Vector3d::UnitX();
  world_from_cam.col(1) = -Eigen::Vector3d::UnitZ();
  world_from_cam.col(2) = Eigen::Vector3d::UnitY();
  const Eigen::Vector3d cam_center(0, -4, 1.5);
  cam.cam_from_world =
      Rigid3d(world_from_cam.transpose(),
              Eigen::Vector3d(-world_from_cam.transpose() * cam_center));
  cam.fx = cam.fy = 300;
  cam.cx = 319.5;
  cam.cy = 239.5;
  cam.width = 640;
  cam.height = 480;
  VisibilityOptions options;
  options.sample_spacing_m = 0.02;
  const VisibilityPredicate visible = FrustumVisibility({cam}, options);
  const double share = ObservedSurfaceShare(hull, visible, options);
  EXPECT_NEAR(share, (1 - 0.5 / 4.0) / 2, 0.01);
  const Eigen::Vector3d top = center + Eigen::Vector3d(0, 0, 0.5);
  EXPECT_TRUE(TopObserved(top, Eigen::Vector3d::UnitZ(), visible, options));
  // A camera close under the crown whose image ends below the top.
  ViewCamera low = cam;
  const Eigen::Vector3d low_center(0, -1.0, 0.8);
  low.cam_from_world =
      Rigid3d(world_from_cam.transpose(),
              Eigen::Vector3d(-world_from_cam.transpose() * low_center));
  low.fy = low.fx = 600;
  const VisibilityPredicate low_visible = FrustumVisibility({low}, options);
  EXPECT_FALSE(
      TopObserved(top, Eigen::Vector3d::UnitZ(), low_visible, options));
  // Flags rule.
  EXPECT_TRUE(
      TopObservedFromBorderFlags({1.0, 2.0, 2.01}, {true, false, false}));
  EXPECT_FALSE(
      TopObservedFromBorderFlags({1.0, 2.0, 2.01}, {false, true, false}));
  VisibilityOptions bad;
  bad.max_depth_m = 0.01;
  EXPECT_THROW(bad.Check(), std::invalid_argument);
}

}  // namespace
}  // namespace treemorph
