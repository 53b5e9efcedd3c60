#include "morphology/segmentation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include "tests/test_support.h"

namespace treemorph {
namespace {

// A tree on flat ground at (x, 0, 0): trunk point 0.3 m up, radius 3 cm.
TreeSeed FlatGroundTree(int t, double x) {
  TreeSeed tree;
  tree.id = "T-" + std::to_string(t);
  tree.trunk_point = Eigen::Vector3d(x, 0, 0.3);
  tree.trunk_radius_m = 0.03;
  Plane g;
  g.point = Eigen::Vector3d(x, 0, 0);
  g.normal = Eigen::Vector3d::UnitZ();
  tree.ground = g;
  return tree;
}

// 15000 points per m^3, uniform in the ellipsoid, labelled t in `truth`.
void AddEllipsoidCrown(const Eigen::Vector3d& centre,
                       const Eigen::Vector3d& semi, int t, std::mt19937_64* rng,
                       PointCloud* cloud, std::vector<int>* truth) {
  std::uniform_real_distribution<double> u(-1, 1);
  const int count =
      static_cast<int>(15000 * 4.0 / 3.0 * M_PI * semi.prod());
  for (int made = 0; made < count;) {
    const Eigen::Vector3d q(u(*rng), u(*rng), u(*rng));
    if (q.norm() > 1) continue;
    cloud->positions.push_back(centre + semi.cwiseProduct(q));
    cloud->colors.push_back({0, 0, 0});
    truth->push_back(t);
    ++made;
  }
}

// Points assigned to a tree other than their own.
size_t PointsGivenToAnotherTree(const Segmentation& seg,
                                const std::vector<int>& truth) {
  size_t n = 0;
  for (size_t i = 0; i < truth.size(); ++i) {
    n += seg.labels[i] >= 0 && seg.labels[i] != truth[i];
  }
  return n;
}

constexpr int kPoleTruth = 100;
constexpr int kGroundTruth = 101;
constexpr int kClutterTruth = 102;

// A row of four trees 1 m apart on a sloped ground (z = 0.06 x + 0.03 y),
// each with a trunk (radius 3 cm, to 0.7 m) and a crown of three random
// ellipsoidal blobs that overlap the neighbours' crowns across the midway
// planes; a trellis pole (radius 4 cm) 0.25 m beside tree 1's trunk; a small
// floating cluster of clutter. Truth label per point.
struct Scene {
  PointCloud cloud;
  std::vector<int> truth;
  std::vector<TreeSeed> trees;
  Eigen::Vector3d pole_point;
  double pole_radius = 0.04;
};

double GroundZ(double x, double y) { return 0.06 * x + 0.03 * y; }

Scene MakeScene(uint64_t seed) {
  Scene s;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, 0.005);
  const Eigen::Vector3d normal = Eigen::Vector3d(-0.06, -0.03, 1).normalized();
  auto add = [&](const Eigen::Vector3d& p, int label) {
    s.cloud.positions.push_back(p);
    s.cloud.colors.push_back({static_cast<uint8_t>(label * 40), 100, 50});
    s.truth.push_back(label);
  };
  for (int t = 0; t < 4; ++t) {
    const double x0 = t * 1.0, y0 = 0.05 * (t % 2);
    const Eigen::Vector3d base(x0, y0, GroundZ(x0, y0));
    TreeSeed seed;
    seed.id = "T-0" + std::to_string(t + 1);
    seed.trunk_axis = Eigen::Vector3d(0.02, 0.0, 1).normalized();
    seed.trunk_point = base + 0.3 * seed.trunk_axis;
    seed.trunk_radius_m = 0.03;
    Plane g;
    g.point = base;
    g.normal = normal;
    seed.ground = g;
    s.trees.push_back(seed);
    // Trunk surface.
    for (int i = 0; i < 800; ++i) {
      const double a = 2 * M_PI * u(rng), h = 0.7 * u(rng);
      const Eigen::Vector3d axis_point = base + h * seed.trunk_axis;
      add(axis_point + 0.03 * Eigen::Vector3d(std::cos(a), std::sin(a), 0), t);
    }
    // Crown blobs: solid samples.
    for (int b = 0; b < 3; ++b) {
      const Eigen::Vector3d c =
          base + Eigen::Vector3d(0.3 * (u(rng) - 0.5), 0.3 * (u(rng) - 0.5),
                                 1.1 + 0.4 * u(rng));
      const Eigen::Vector3d axes(0.35 + 0.12 * u(rng), 0.35 + 0.2 * u(rng),
                                 0.3 + 0.15 * u(rng));
      int made = 0;
      while (made < 2000) {
        const Eigen::Vector3d q(2 * u(rng) - 1, 2 * u(rng) - 1, 2 * u(rng) - 1);
        if (q.norm() > 1) continue;
        add(c + q.cwiseProduct(axes), t);
        ++made;
      }
    }
  }
  // Pole beside tree 1 (index 1), from the ground up to 2.2 m.
  const Eigen::Vector3d pole_foot(1.25, 0.15, GroundZ(1.25, 0.15));
  s.pole_point = pole_foot;
  for (int i = 0; i < 1500; ++i) {
    const double a = 2 * M_PI * u(rng), h = 2.2 * u(rng);
    add(pole_foot + Eigen::Vector3d(s.pole_radius * std::cos(a),
                                    s.pole_radius * std::sin(a), h),
        kPoleTruth);
  }
  // Ground (1 cm noise below a 5 cm removal band).
  for (int i = 0; i < 8000; ++i) {
    const double x = -0.8 + 4.6 * u(rng), y = -1.0 + 2.0 * u(rng);
    add(Eigen::Vector3d(x, y, GroundZ(x, y) + 0.01 * (2 * u(rng) - 1)),
        kGroundTruth);
  }
  // Floating clutter, 0.5 m off tree 2's crown (a small isolated component).
  for (int i = 0; i < 40; ++i) {
    add(Eigen::Vector3d(2.0, 1.2, 1.0) +
            Eigen::Vector3d(noise(rng), noise(rng), noise(rng)),
        kClutterTruth);
  }
  return s;
}

TEST(SegmentationTest, OverlappingCrownsPoleAndClutter) {
  const Scene s = MakeScene(42);
  const Segmentation seg = SegmentTrees(s.cloud, s.trees);
  ASSERT_EQ(seg.trees.size(), 4u);
  ASSERT_EQ(seg.labels.size(), s.cloud.size());
  size_t tree_points = 0, right = 0, pole_points = 0, pole_removed = 0,
         ground_points = 0, ground_removed = 0, clutter_kept = 0;
  size_t trunk_as_pole = 0;
  for (size_t i = 0; i < s.cloud.size(); ++i) {
    const int t = s.truth[i], l = seg.labels[i];
    if (t >= 0 && t < 4) {
      ++tree_points;
      right += l == t;
      trunk_as_pole += l == kLabelPole && s.cloud.positions[i].z() < 0.7;
    } else if (t == kPoleTruth) {
      // Pole points above the ground band.
      if (s.cloud.positions[i].z() -
              GroundZ(s.cloud.positions[i].x(), s.cloud.positions[i].y()) >
          0.06) {
        ++pole_points;
        pole_removed += l == kLabelPole;
      }
    } else if (t == kGroundTruth) {
      ++ground_points;
      ground_removed += l == kLabelGround;
    } else if (t == kClutterTruth) {
      clutter_kept += l >= 0;
    }
  }
  const double right_share = static_cast<double>(right) / tree_points;
  std::printf("right tree: %.4f, pole removed %zu / %zu\n", right_share,
              pole_removed, pole_points);
  EXPECT_GT(right_share, 0.95);
  EXPECT_EQ(ground_removed, ground_points);
  EXPECT_GT(pole_removed, 0.98 * pole_points);
  EXPECT_EQ(trunk_as_pole, 0u);
  EXPECT_EQ(clutter_kept, 0u);
  // The pole was detected near the truth, at tree 1 only.
  ASSERT_TRUE(seg.trees[1].pole.has_value());
  EXPECT_TRUE(seg.trees[1].pole_detected);
  const Eigen::Vector3d d = seg.trees[1].pole->point - s.pole_point;
  EXPECT_LT(std::hypot(d.x(), d.y()), 0.01);
  EXPECT_NEAR(seg.trees[1].pole->radius_m, s.pole_radius, 0.005);
  EXPECT_FALSE(seg.trees[0].pole.has_value());
  EXPECT_FALSE(seg.trees[2].pole.has_value());
  EXPECT_FALSE(seg.trees[3].pole.has_value());
  // Track order; the cuts between neighbours (density valleys) inside the
  // search window and consistent from both sides (their halves add up to
  // the midway halves); the end trees mirror half the spacing.
  EXPECT_EQ(seg.track_order, (std::vector<size_t>{0, 1, 2, 3}));
  for (const TreeSegment& t : seg.trees) EXPECT_EQ(t.status, "ok");
  SegmentationOptions midway;
  midway.cut_at_density_valley = false;
  const Segmentation mid = SegmentTrees(s.cloud, s.trees, midway);
  for (int k = 0; k < 3; ++k) {
    const double span = mid.trees[k].half_length_after_m +
                        mid.trees[k + 1].half_length_before_m;
    EXPECT_NEAR(span, 1.0, 0.01);
    EXPECT_NEAR(mid.trees[k].half_length_after_m, 0.5 * span, 1e-9);
    EXPECT_NEAR(seg.trees[k].half_length_after_m +
                    seg.trees[k + 1].half_length_before_m,
                span, 1e-9);
    EXPECT_GE(seg.trees[k].half_length_after_m, 0.25 * span - 1e-9);
    EXPECT_LE(seg.trees[k].half_length_after_m, 0.75 * span + 1e-9);
  }
  EXPECT_NEAR(seg.trees[0].half_length_before_m,
              mid.trees[0].half_length_after_m, 1e-9);
  EXPECT_NEAR(seg.trees[3].half_length_after_m,
              mid.trees[3].half_length_before_m, 1e-9);
  // Midway cuts assign fewer points right.
  size_t right_mid = 0;
  for (size_t i = 0; i < s.cloud.size(); ++i) {
    right_mid += s.truth[i] >= 0 && s.truth[i] < 4 && mid.labels[i] == s.truth[i];
  }
  std::printf("right tree, midway cuts: %.4f\n",
              static_cast<double>(right_mid) / tree_points);
  EXPECT_LE(right_mid, right);
}

// A small crown (radius 0.45 m) beside a large one (0.85 m), trunks 1.2 m
// apart: the crowns overlap from 0.35 to 0.45 m, and the density along
// the track is least where the large crown starts (0.35 m; in the overlap
// the sum of the two cross-sections is concave). Midway (0.6 m) the small
// tree takes the large crown's overhang from 0.35 to 0.6 m; at the valley
// only the overlap is contested.
TEST(SegmentationTest, CutAtTheDensityValleyBetweenUnequalCrowns) {
  PointCloud cloud;
  std::vector<int> truth;
  std::mt19937_64 rng(5);
  const double xs[2] = {0.0, 1.2}, radii[2] = {0.45, 0.85};
  std::vector<TreeSeed> trees;
  for (int t = 0; t < 2; ++t) {
    trees.push_back(FlatGroundTree(t, xs[t]));
    // The same density in both crowns.
    AddEllipsoidCrown(Eigen::Vector3d(xs[t], 0, 1.0 + radii[t]),
                      Eigen::Vector3d::Constant(radii[t]), t, &rng, &cloud,
                      &truth);
  }
  const auto stolen = [&](const Segmentation& seg) {
    return PointsGivenToAnotherTree(seg, truth);
  };
  const Segmentation valley = SegmentTrees(cloud, trees);
  SegmentationOptions midway;
  midway.cut_at_density_valley = false;
  const Segmentation mid = SegmentTrees(cloud, trees, midway);
  std::printf("cut at %.3f m; points given to the other tree: valley %zu, "
              "midway %zu\n",
              valley.trees[0].half_length_after_m, stolen(valley), stolen(mid));
  EXPECT_GT(valley.trees[0].half_length_after_m, 0.30);
  EXPECT_LT(valley.trees[0].half_length_after_m, 0.45);
  EXPECT_NEAR(mid.trees[0].half_length_after_m, 0.6, 1e-9);
  EXPECT_GT(stolen(mid), 150u);
  EXPECT_LT(stolen(valley), stolen(mid) / 3);
  // Too few points between the trunks: midway.
  SegmentationOptions few;
  few.cut_min_points = static_cast<int>(cloud.size()) + 1;
  EXPECT_NEAR(SegmentTrees(cloud, trees, few).trees[0].half_length_after_m,
              0.6, 1e-9);
}

// Crowns that interleave in height (as on row30, seed 1): the first tree's
// crown reaches 0.56 m towards its neighbour at 1.6-2.2 m, the second's low
// lobe comes to 0.34 m from the first trunk at 1.0-1.4 m. The crowns do not
// touch, but no vertical plane parts them: the cut per height band does.
TEST(SegmentationTest, CrownsInterleavedInHeightAreCutPerBand) {
  PointCloud cloud;
  std::vector<int> truth;
  std::mt19937_64 rng(9);
  const double xs[2] = {0.0, 0.9};
  const Eigen::Vector3d centres[2] = {{0.0, 0, 1.9}, {0.9, 0, 1.2}};
  const Eigen::Vector3d semi[2] = {{0.56, 0.4, 0.3}, {0.56, 0.4, 0.2}};
  std::vector<TreeSeed> trees;
  for (int t = 0; t < 2; ++t) {
    trees.push_back(FlatGroundTree(t, xs[t]));
    AddEllipsoidCrown(centres[t], semi[t], t, &rng, &cloud, &truth);
  }
  const auto stolen = [&](const Segmentation& seg) {
    return PointsGivenToAnotherTree(seg, truth);
  };
  const Segmentation banded = SegmentTrees(cloud, trees);
  SegmentationOptions plane;
  plane.cut_band_m = 0;
  const Segmentation one = SegmentTrees(cloud, trees, plane);
  std::printf("points given to the other tree (of %zu): per band %zu, "
              "one plane %zu\n",
              cloud.size(), stolen(banded), stolen(one));
  EXPECT_EQ(stolen(banded), 0u);
  EXPECT_GT(stolen(one), 200u);
  // The bands' valleys here are empty gaps: the strictest gap test (an
  // empty valley) keeps them.
  SegmentationOptions strict;
  strict.cut_band_max_valley_depth = 0;
  EXPECT_EQ(stolen(SegmentTrees(cloud, trees, strict)), 0u);
  strict.cut_band_max_valley_depth = 1.5;
  EXPECT_THROW(strict.Check(), std::invalid_argument);
  strict.cut_band_max_valley_depth = 0.1;
  strict.cut_band_m = -0.1;
  EXPECT_THROW(strict.Check(), std::invalid_argument);
}

// The pole stands plumb while "up" follows the 3.8 degree ground slope, and
// the crown hides it from 0.8 to 1.9 m: above the crown it is 7+ cm off
// where it was last seen. Tracked along the line of its centres, its top
// (to 3.0 m, above the crowns) goes too and cannot become a tree's height.
TEST(SegmentationTest, PoleHiddenByTheCrownIsTrackedAboveIt) {
  Scene s = MakeScene(42);
  Scene hidden;
  for (size_t i = 0; i < s.cloud.size(); ++i) {
    const double z = s.cloud.positions[i].z();
    if (s.truth[i] == kPoleTruth && z > 0.8 && z < 1.9) continue;
    hidden.cloud.positions.push_back(s.cloud.positions[i]);
    hidden.cloud.colors.push_back(s.cloud.colors[i]);
    hidden.truth.push_back(s.truth[i]);
  }
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> u(0, 1);
  for (int i = 0; i < 600; ++i) {
    const double a = 2 * M_PI * u(rng), h = 2.2 + 0.8 * u(rng);
    hidden.cloud.positions.push_back(
        s.pole_point + Eigen::Vector3d(s.pole_radius * std::cos(a),
                                       s.pole_radius * std::sin(a), h));
    hidden.cloud.colors.push_back({0, 0, 0});
    hidden.truth.push_back(kPoleTruth);
  }
  const Segmentation seg = SegmentTrees(hidden.cloud, s.trees);
  ASSERT_TRUE(seg.trees[1].pole_detected);
  size_t above = 0, above_in_tree = 0;
  for (size_t i = 0; i < hidden.cloud.size(); ++i) {
    if (hidden.truth[i] != kPoleTruth || hidden.cloud.positions[i].z() < 1.9)
      continue;
    ++above;
    above_in_tree += seg.labels[i] >= 0;
  }
  EXPECT_GT(above, 500u);
  EXPECT_EQ(above_in_tree, 0u);
}

// A row's end post (radius 5 cm), 0.62 m beyond the last trunk and leaning
// 4 degrees outwards, as the synthetic rows place it: inside the end tree's
// half-cylinder (reach sqrt(2) * 0.5 m). Its whole arc is fitted (radius and
// centre right), and it leaves the tree from the ground to its top.
TEST(SegmentationTest, EndPostBeyondTheLastTreeIsFittedWhole) {
  Scene s = MakeScene(44);
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(0, 1);
  const double radius = 0.05, lean = 4 * M_PI / 180;
  const Eigen::Vector3d foot(3.62, 0.05, GroundZ(3.62, 0.05));
  const Eigen::Vector3d axis(std::sin(lean), 0, std::cos(lean));
  for (int i = 0; i < 2500; ++i) {
    const double a = 2 * M_PI * u(rng), h = 3.0 * u(rng);
    s.cloud.positions.push_back(
        foot + h * axis +
        radius * Eigen::Vector3d(std::cos(a), std::sin(a), 0));
    s.cloud.colors.push_back({0, 0, 0});
    s.truth.push_back(kPoleTruth + 10);
  }
  const Segmentation seg = SegmentTrees(s.cloud, s.trees);
  ASSERT_TRUE(seg.trees[3].pole_detected);
  EXPECT_NEAR(seg.trees[3].pole->radius_m, radius, 0.005);
  // Centre at the pole's mean search height (about 0.35 m up the lean).
  const Eigen::Vector3d c = seg.trees[3].pole->point;
  const Eigen::Vector3d on_axis = foot + (c.z() - foot.z()) / axis.z() * axis;
  EXPECT_LT(std::hypot(c.x() - on_axis.x(), c.y() - on_axis.y()), 0.01);
  size_t post = 0, post_in_tree = 0;
  for (size_t i = 0; i < s.cloud.size(); ++i) {
    if (s.truth[i] != kPoleTruth + 10) continue;
    const Eigen::Vector3d& x = s.cloud.positions[i];
    if (x.z() - GroundZ(x.x(), x.y()) < 0.06) continue;  // ground band
    ++post;
    post_in_tree += seg.labels[i] >= 0;
  }
  EXPECT_GT(post, 2000u);
  EXPECT_LT(post_in_tree, 0.01 * post);
  // The interior pole of tree 1 is still found as before.
  EXPECT_TRUE(seg.trees[1].pole_detected);
  EXPECT_FALSE(seg.trees[0].pole.has_value());
  EXPECT_FALSE(seg.trees[2].pole.has_value());
}

TEST(SegmentationTest, GivenPoleIsRemovedWithoutDetection) {
  const Scene s = MakeScene(43);
  std::vector<TreeSeed> trees = s.trees;
  Pole pole;
  pole.point = s.pole_point;
  pole.radius_m = s.pole_radius;
  trees[1].pole = pole;
  SegmentationOptions options;
  options.detect_pole = false;
  const Segmentation seg = SegmentTrees(s.cloud, trees, options);
  EXPECT_FALSE(seg.trees[1].pole_detected);
  size_t left = 0;
  for (size_t i = 0; i < s.cloud.size(); ++i) {
    left += s.truth[i] == kPoleTruth && seg.labels[i] >= 0;
  }
  EXPECT_EQ(left, 0u);
}

// Top view geometry: cuboid of limited width and the two half-cylinders of
// radius sqrt(2) d_s around each trunk; the end trees' mirrored planes.
TEST(SegmentationTest, CuboidAndHalfCylinders) {
  std::vector<TreeSeed> trees(2);
  for (int t = 0; t < 2; ++t) {
    trees[t].id = "T-" + std::to_string(t);
    trees[t].trunk_point = Eigen::Vector3d(2.0 * t, 0, 0.3);
    trees[t].ground = Plane{};
  }
  // d_s = 1 for both trees (spacing 2, mirrored ends).
  PointCloud cloud;
  const std::vector<Eigen::Vector3d> probes = {
      {0.9, 0.0, 1.0},    // cuboid of tree 0
      {1.1, 0.0, 1.0},    // cuboid of tree 1
      {0.0, 1.3, 1.0},    // outside the 0.5 m cuboid width, in the cylinder
      {0.0, 1.5, 1.0},    // outside R_s = 1.414
      {-1.2, 0.0, 1.0},   // beyond the mirrored end plane, in the cylinder
      {-1.5, 0.0, 1.0},   // beyond the cylinder
      {0.98, 0.95, 1.0},  // outside the cuboid width; cylinders of both
                          // trees: the nearer trunk (tree 0) wins
      {0.0, 0.0, 0.02},   // ground band
  };
  cloud.positions = probes;
  SegmentationOptions options;
  options.cuboid_half_width_m = 0.5;
  options.remove_pole = false;
  options.remove_small_components = false;
  const Segmentation seg = SegmentTrees(cloud, trees, options);
  EXPECT_EQ(seg.labels, (std::vector<int>{0, 1, 0, kLabelUnassigned, 0,
                                          kLabelUnassigned, 0, kLabelGround}));
  options.use_half_cylinders = false;
  const Segmentation no_cyl = SegmentTrees(cloud, trees, options);
  EXPECT_EQ(no_cyl.labels[2], kLabelUnassigned);
  EXPECT_EQ(no_cyl.labels[4], kLabelUnassigned);
  // An explicit end half-length replaces the mirrored one.
  options.use_half_cylinders = true;
  options.end_half_length_m = 1.6;
  const Segmentation ends = SegmentTrees(cloud, trees, options);
  EXPECT_EQ(ends.labels[5], 0);

  // The default cuboid is the paper's square: half-width d_s (= 1 here),
  // inside the half-cylinders' circle. A point 1.05 m across the row and
  // 0.95 m along is outside both (1.416 > sqrt(2)); a wider fixed cuboid
  // takes it.
  PointCloud alley;
  alley.positions = {{-0.95, 1.05, 1.0}, {-0.95, 0.95, 1.0}, {0.3, 0.99, 1.0}};
  SegmentationOptions square;
  square.remove_pole = false;
  square.remove_small_components = false;
  square.use_half_cylinders = false;
  EXPECT_EQ(SegmentTrees(alley, trees, square).labels,
            (std::vector<int>{kLabelUnassigned, 0, 0}));
  square.use_half_cylinders = true;
  EXPECT_EQ(SegmentTrees(alley, trees, square).labels[0], kLabelUnassigned);
  square.cuboid_half_width_m = 1.2;
  EXPECT_EQ(SegmentTrees(alley, trees, square).labels[0], 0);
}

// Wires: a wire along the row (2 cm point spacing, 3 mm noise) through a
// crown; a branch rising at 40 degrees; a horizontal bar ACROSS the row.
// Only the wire outside the crown is a wire; the crown, the branch and the
// bar are not.
TEST(SegmentationTest, WirePointsAlongTheRowOutsideTheCrowns) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n(0.0, 0.003);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Eigen::Vector3d> pts;
  // 0 wire clear of the crown (by more than the search radius) and of its
  // own ends, 1 wire inside the crown, 2 crown, 3 branch, 4 bar across,
  // 5 wire near the crown's surface or its ends (not checked).
  std::vector<int> kind;
  for (double x = -1.0; x <= 1.0 + 1e-9; x += 0.02) {
    const double ax = std::abs(x);
    pts.emplace_back(x + n(rng), 0.02 + n(rng), 1.5 + n(rng));
    kind.push_back(ax < 0.3 ? 1 : (ax > 0.44 && ax < 0.91 ? 0 : 5));
  }
  for (int i = 0; i < 6000; ++i) {  // crown: filled ball of radius 0.35
    Eigen::Vector3d d(u(rng), u(rng), u(rng));
    if (d.norm() > 1.0) continue;
    pts.push_back(Eigen::Vector3d(0, 0, 1.5) + 0.35 * d);
    kind.push_back(2);
  }
  const Eigen::Vector3d bdir =
      Eigen::Vector3d(std::cos(40 * M_PI / 180), 0, std::sin(40 * M_PI / 180));
  for (double s = 0.0; s <= 0.6; s += 0.02) {
    pts.push_back(Eigen::Vector3d(1.5, 0.3, 0.6) + s * bdir +
                  Eigen::Vector3d(n(rng), n(rng), n(rng)));
    kind.push_back(3);
  }
  for (double y = -0.5; y <= 0.5; y += 0.02) {
    pts.emplace_back(-1.6 + n(rng), y + n(rng), 1.0 + n(rng));
    kind.push_back(4);
  }
  SegmentationOptions o;
  const std::vector<bool> wire = DetectWirePoints(
      pts, Eigen::Vector3d(1, 0.05, 0).normalized(), Eigen::Vector3d::UnitZ(), o);
  int count[6] = {0, 0, 0, 0, 0, 0}, flagged[6] = {0, 0, 0, 0, 0, 0};
  for (size_t i = 0; i < pts.size(); ++i) {
    ++count[kind[i]];
    flagged[kind[i]] += wire[i];
  }
  EXPECT_GE(flagged[0], 0.95 * count[0]) << count[0];
  // Inside the crown (|x| < 0.3): the wire is bridged from both sides; of
  // the crown only the points within the tube around the wire go.
  EXPECT_GE(flagged[1], 0.9 * count[1]);
  EXPECT_LE(flagged[2], 0.02 * count[2]);
  o.wire_extend_m = 0;
  o.wire_bridge_max_gap_m = 0;
  const std::vector<bool> not_followed = DetectWirePoints(
      pts, Eigen::Vector3d(1, 0.05, 0).normalized(), Eigen::Vector3d::UnitZ(), o);
  int inside = 0;
  for (size_t i = 0; i < pts.size(); ++i) inside += kind[i] == 1 && not_followed[i];
  EXPECT_LE(inside, 0.2 * count[1]);
  EXPECT_EQ(flagged[3], 0);
  EXPECT_EQ(flagged[4], 0);
}

// A sagging wire (9 cm over its 6 m span) seen as two strands 4 cm apart
// (the two sides' images after merging), each a ribbon across the row
// (8 mm) as in a fused cloud, passes through the lower part of a crown
// 1.2 m long. Both strands are bridged through it: the wire points inside
// the crown go, the crown keeps all but a few per cent of its points.
TEST(SegmentationTest, SaggingWireIsBridgedThroughAWideCrown) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> across(0.0, 0.008), up(0.0, 0.003);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Eigen::Vector3d> pts;
  std::vector<int> kind;  // 0 wire outside the crown, 1 inside, 2 crown
  const Eigen::Vector3d centre(0.2, 0.0, 1.05);
  const Eigen::Vector3d semi(0.6, 0.35, 0.4);
  const auto in_crown = [&](const Eigen::Vector3d& p, double grow) {
    return (p - centre).cwiseQuotient(semi + Eigen::Vector3d::Constant(grow))
               .norm() < 1.0;
  };
  for (double strand : {0.0, -0.04}) {
    for (double x = -3.0; x <= 3.0 + 1e-9; x += 0.015) {
      const double f = (x + 3.0) / 6.0;
      const Eigen::Vector3d p(x, 0.01 + across(rng),
                              0.9 + strand - 0.09 * 4 * f * (1 - f) + up(rng));
      if (in_crown(p, 0.1) && !in_crown(p, -0.05)) continue;  // near surface
      pts.push_back(p);
      kind.push_back(in_crown(p, 0.0) ? 1 : 0);
    }
  }
  for (int i = 0; i < 20000; ++i) {  // crown: a filled ellipsoid
    const Eigen::Vector3d d(u(rng), u(rng), u(rng));
    if (d.norm() > 1.0) continue;
    pts.push_back(centre + d.cwiseProduct(semi));
    kind.push_back(2);
  }
  SegmentationOptions o;
  int num_wires = 0;
  const std::vector<bool> wire =
      DetectWirePoints(pts, Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitZ(),
                       o, nullptr, &num_wires);
  int count[3] = {0, 0, 0}, flagged[3] = {0, 0, 0};
  for (size_t i = 0; i < pts.size(); ++i) {
    ++count[kind[i]];
    flagged[kind[i]] += wire[i];
  }
  ASSERT_GT(count[1], 60);
  EXPECT_GE(num_wires, 2);
  EXPECT_GE(flagged[0], 0.95 * count[0]) << count[0];
  EXPECT_GE(flagged[1], 0.9 * count[1]) << count[1];
  EXPECT_LE(flagged[2], 0.03 * count[2]) << count[2];
  // Without bridging, the local lines followed wire_extend_m into the crown
  // take a quarter of the wire inside it; without either, almost none.
  const auto inside = [&](const SegmentationOptions& opt) {
    const std::vector<bool> w = DetectWirePoints(
        pts, Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitZ(), opt);
    int k = 0;
    for (size_t i = 0; i < pts.size(); ++i) k += kind[i] == 1 && w[i];
    return k;
  };
  o.wire_bridge_max_gap_m = 0;
  EXPECT_LE(inside(o), 0.5 * count[1]);
  o.wire_extend_m = 0;
  EXPECT_LE(inside(o), 0.1 * count[1]);
}

// A trellis pole between two trunks 1 m apart, its foot 0.6 m from the
// first, leaning 6 degrees towards it in the row's frame (whose "up" is the
// local grounds' mean normal, a few degrees off the plumb): it spans the
// whole gap between the crowns (0.35-0.65 m), so every cutting plane
// crosses it. It is found between
// the trunks and removed whole; neither tree keeps any of it (the first
// kept its top when poles were only sought in each tree's own points).
TEST(SegmentationTest, PoleBetweenTrunksLeaningAcrossTheCutIsRemovedWhole) {
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> u(0, 1);
  PointCloud cloud;
  std::vector<int> truth;
  const auto add = [&](const Eigen::Vector3d& p, int label) {
    cloud.positions.push_back(p);
    cloud.colors.push_back({60, 95, 45});
    truth.push_back(label);
  };
  std::vector<TreeSeed> trees;
  for (int t = 0; t < 2; ++t) {
    const Eigen::Vector3d base(t * 1.0, 0, 0);
    TreeSeed seed;
    seed.id = "T-0" + std::to_string(t + 1);
    seed.trunk_point = base + Eigen::Vector3d(0, 0, 0.3);
    seed.trunk_radius_m = 0.03;
    Plane g;
    g.point = base;
    g.normal = Eigen::Vector3d::UnitZ();
    seed.ground = g;
    trees.push_back(seed);
    for (int i = 0; i < 1000; ++i) {
      const double a = 2 * M_PI * u(rng);
      add(base + Eigen::Vector3d(0.03 * std::cos(a), 0.03 * std::sin(a),
                                 1.0 * u(rng)),
          t);
    }
    const Eigen::Vector3d centre = base + Eigen::Vector3d(0, 0, 1.5 - 0.1 * t);
    for (int made = 0; made < 6000;) {
      const Eigen::Vector3d q(2 * u(rng) - 1, 2 * u(rng) - 1, 2 * u(rng) - 1);
      if (q.norm() > 1) continue;
      add(centre + q.cwiseProduct(Eigen::Vector3d(0.35, 0.35, 0.5 - 0.05 * t)),
          t);
      ++made;
    }
  }
  const double lean = 6 * M_PI / 180;
  const Eigen::Vector3d foot(0.6, 0.01, -0.1);
  const Eigen::Vector3d axis(-std::sin(lean), 0, std::cos(lean));
  const Eigen::Vector3d side = axis.cross(Eigen::Vector3d::UnitY()).normalized();
  for (int i = 0; i < 4000; ++i) {
    const double a = 2 * M_PI * u(rng), h = 2.7 * u(rng);
    add(foot + h * axis +
            0.05 * (std::cos(a) * side + std::sin(a) * Eigen::Vector3d::UnitY()),
        kPoleTruth);
  }
  const Segmentation seg = SegmentTrees(cloud, trees);
  size_t pole = 0, pole_removed = 0, pole_in_tree = 0, tree = 0, right = 0;
  for (size_t i = 0; i < cloud.size(); ++i) {
    const int l = seg.labels[i];
    if (truth[i] == kPoleTruth) {
      if (cloud.positions[i].z() < 0.06) continue;  // ground band
      ++pole;
      pole_removed += l == kLabelPole;
      pole_in_tree += l >= 0;
    } else if (cloud.positions[i].z() >= 0.06) {
      ++tree;
      right += l == truth[i];
    }
  }
  EXPECT_GE(pole_removed, 0.97 * pole) << pole;
  EXPECT_LE(pole_in_tree, 0.005 * pole) << pole;
  EXPECT_GE(right, 0.99 * tree) << tree;
  EXPECT_TRUE(seg.trees[0].pole_detected || seg.trees[1].pole_detected);
}

TEST(SegmentationTest, TreeWithoutGroundIsReportedOthersSegmented) {
  Scene s = MakeScene(44);
  s.trees[2].ground.reset();
  const Segmentation seg = SegmentTrees(s.cloud, s.trees);
  EXPECT_EQ(seg.trees[2].status, "no_ground");
  EXPECT_EQ(seg.trees[0].status, "ok");
  EXPECT_GT(seg.trees[3].point_indices.size(), 5000u);
  for (auto& t : s.trees) t.ground.reset();
  EXPECT_THROW(SegmentTrees(s.cloud, s.trees), std::invalid_argument);
}

TEST(SegmentationTest, VoxelComponentsAndPoleDetectionAlone) {
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 10; ++i) points.emplace_back(0.04 * i, 0, 0);
  for (int i = 0; i < 5; ++i) points.emplace_back(5 + 0.04 * i, 0, 0);
  std::vector<size_t> sizes;
  const std::vector<int> comp = VoxelComponents(points, 0.05, &sizes);
  ASSERT_EQ(sizes.size(), 2u);
  EXPECT_EQ(sizes[comp[0]], 10u);
  EXPECT_EQ(sizes[comp[12]], 5u);
  // A blob without a vertical circle: no pole.
  std::mt19937_64 rng(1);
  std::normal_distribution<double> g(0, 0.1);
  std::vector<Eigen::Vector3d> blob;
  for (int i = 0; i < 400; ++i) blob.emplace_back(g(rng), g(rng), 0.3 + g(rng));
  EXPECT_FALSE(DetectVerticalPole(blob, {0, 0, 1}, SegmentationOptions{}));
}

TEST(SegmentationTest, OptionsAreChecked) {
  SegmentationOptions o;
  o.pole_max_radius_m = 0.001;
  test::ExpectInvalidArgumentNaming([&] { o.Check(); }, "pole_max_radius_m");
  o = SegmentationOptions{};
  o.component_voxel_m = 0;
  EXPECT_THROW(o.Check(), std::invalid_argument);
  o = SegmentationOptions{};
  o.wire_bridge_max_gap_m = -0.1;
  EXPECT_THROW(o.Check(), std::invalid_argument);
  o = SegmentationOptions{};
  o.wire_tube_max_m = 0.5 * o.wire_tube_min_m;
  test::ExpectInvalidArgumentNaming([&] { o.Check(); }, "wire_tube_max_m");
}

}  // namespace
}  // namespace treemorph
