#include "synth/scene.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace treemorph::synth {
namespace {

SynthConfig SmallConfig() {
  SynthConfig c = PresetConfig("tiny");
  c.scene.num_trees = 3;
  return c;
}

TEST(SynthScene, SingleEllipsoidVolumeMatchesFormula) {
  Ellipsoid e;
  e.center = Eigen::Vector3d(0.3, -0.2, 1.5);
  e.semi_axes = Eigen::Vector3d(0.4, 0.3, 0.5);
  e.rotation =
      Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  double err = 0;
  const double v = UnionVolumeByColumns({e}, 0.004, &err);
  EXPECT_NEAR(v, e.Volume(), 1e-4 * e.Volume());
  EXPECT_LT(err, 1e-3 * e.Volume());
}

TEST(SynthScene, DisjointAndNestedUnions) {
  Ellipsoid a, b, c;
  a.semi_axes = Eigen::Vector3d(0.2, 0.2, 0.3);
  b = a;
  b.center = Eigen::Vector3d(1.0, 0, 0);  // disjoint
  c = a;
  c.semi_axes *= 0.5;  // inside a
  const double v = UnionVolumeByColumns({a, b, c}, 0.003, nullptr);
  EXPECT_NEAR(v, 2 * a.Volume(), 2e-4 * v);
}

TEST(SynthScene, CanopyVolumesAgreeWithMonteCarlo) {
  const Scene scene = BuildScene(SmallConfig());
  ASSERT_EQ(scene.trees.size(), 3u);
  for (const Tree& t : scene.trees) {
    ASSERT_GE(t.blobs.size(), 3u);
    // The reported integration error is below 1% of the volume.
    EXPECT_LT(t.canopy_volume_error_m3, 0.01 * t.canopy_volume_m3) << t.id;
    double se = 0;
    const double mc = UnionVolumeMonteCarlo(t.blobs, 400000, 99, &se);
    EXPECT_NEAR(t.canopy_volume_m3, mc, 4 * se + 1e-4) << t.id;
    EXPECT_LT(se, 0.005 * mc);
    // The union is at most the sum and at least the largest blob.
    double sum = 0, largest = 0;
    for (const Ellipsoid& e : t.blobs) {
      sum += e.Volume();
      largest = std::max(largest, e.Volume());
    }
    EXPECT_LE(t.canopy_volume_m3, sum * (1 + 1e-3));
    EXPECT_GE(t.canopy_volume_m3, largest * (1 - 1e-3));
  }
}

// Checks that `hull` is the convex hull of `points`: every point lies inside
// every facet plane, and every hull vertex is one of the points.
void ExpectIsHull(const ConvexHull& hull,
                  const std::vector<Eigen::Vector3d>& points) {
  for (const Eigen::Vector3i& f : hull.facets) {
    const Eigen::Vector3d a = hull.vertices[f[0]], b = hull.vertices[f[1]],
                          c = hull.vertices[f[2]];
    const Eigen::Vector3d n = (b - a).cross(c - a);
    if (n.norm() < 1e-15) continue;
    const Eigen::Vector3d u = n.normalized();
    double worst = -1e9;
    for (const Eigen::Vector3d& p : points)
      worst = std::max(worst, u.dot(p - a));
    EXPECT_LT(worst, 1e-7);
  }
  for (const Eigen::Vector3d& v : hull.vertices) {
    double best = 1e9;
    for (const Eigen::Vector3d& p : points)
      best = std::min(best, (p - v).norm());
    EXPECT_LT(best, 1e-12);
  }
}

TEST(SynthScene, ConvexHullOfCubeWithInteriorPoints) {
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 8; ++i)
    pts.emplace_back(i & 1, (i >> 1) & 1, (i >> 2) & 1);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0.01, 0.99);
  for (int i = 0; i < 200; ++i) pts.emplace_back(u(rng), u(rng), u(rng));
  const ConvexHull hull = ComputeConvexHull(pts);
  EXPECT_NEAR(hull.volume, 1.0, 1e-12);
  EXPECT_EQ(hull.vertices.size(), 8u);
  ExpectIsHull(hull, pts);
}

TEST(SynthScene, CanopyHullVolumeIsTheHullOfTheLeaves) {
  const Scene scene = BuildScene(SmallConfig());
  for (const Tree& t : scene.trees) {
    const Mesh* leaves = nullptr;
    for (const Mesh& m : scene.meshes) {
      if (m.part == Part::kFoliage && m.tree == &t - &scene.trees[0])
        leaves = &m;
    }
    ASSERT_NE(leaves, nullptr);
    EXPECT_EQ(static_cast<int>(leaves->positions.size()), 4 * t.num_leaves);
    std::vector<Eigen::Vector3d> pts;
    for (const Eigen::Vector3f& p : leaves->positions)
      pts.push_back(p.cast<double>());
    const ConvexHull hull = ComputeConvexHull(pts);
    // Mesh positions are floats: volumes agree to float precision.
    EXPECT_NEAR(hull.volume, t.convex_hull_volume_m3, 1e-5 * hull.volume)
        << t.id;
    ExpectIsHull(hull, pts);
    // Independent integration of the hull: Monte Carlo with its facets.
    Eigen::AlignedBox3d box;
    box.setEmpty();
    for (const auto& p : pts) box.extend(p);
    std::mt19937_64 rng(5);
    int inside = 0;
    const int n = 100000;
    for (int i = 0; i < n; ++i) {
      Eigen::Vector3d p;
      for (int k = 0; k < 3; ++k) {
        p[k] = std::uniform_real_distribution<double>(box.min()[k],
                                                      box.max()[k])(rng);
      }
      bool in = true;
      for (const Eigen::Vector3i& f : hull.facets) {
        const Eigen::Vector3d a = hull.vertices[f[0]];
        const Eigen::Vector3d nn =
            (hull.vertices[f[1]] - a).cross(hull.vertices[f[2]] - a);
        if (nn.dot(p - a) > 0) {
          in = false;
          break;
        }
      }
      inside += in;
    }
    const double frac = static_cast<double>(inside) / n;
    const double mc = frac * box.volume();
    const double se = box.volume() * std::sqrt(frac * (1 - frac) / n);
    EXPECT_NEAR(hull.volume, mc, 4 * se) << t.id;
    // The canopy solid contains the leaves; its hull contains the leaf hull.
    EXPECT_LE(t.convex_hull_volume_m3, t.canopy_blob_hull_volume_m3 * 1.001);
  }
}

TEST(SynthScene, TreeGroundTruthMatchesGeometry) {
  const Scene scene = BuildScene(SmallConfig());
  const SceneConfig& s = scene.config.scene;
  for (size_t i = 0; i < scene.trees.size(); ++i) {
    const Tree& t = scene.trees[i];
    // Base on the local plane and on the axis.
    EXPECT_NEAR(t.local_ground.SignedDistance(t.base), 0, 1e-12);
    const Eigen::Vector3d d = t.base - t.axis_ground_point;
    EXPECT_LT((d - d.dot(t.axis) * t.axis).norm(), 1e-12);
    EXPECT_NEAR(t.axis.norm(), 1, 1e-12);
    EXPECT_LE(std::acos(t.axis.z()), s.trunk_tilt_max_deg * M_PI / 180 + 1e-9);
    // Local plane close to the heightfield at the trunk.
    EXPECT_LT(
        std::abs(t.base.z() - scene.ground.Height(t.base.x(), t.base.y())),
        0.02);
    // Diameter in the configured range (the bulge is negligible there).
    const double dia = t.DiameterAtMeasurementHeight();
    EXPECT_GE(dia, s.trunk_diameter_min_m * 0.999);
    EXPECT_LE(dia, s.trunk_diameter_max_m * 1.001);
    EXPECT_GT(t.RadiusAt(t.graft_s_m),
              1.1 * t.RadiusAt(t.measurement_height_m));
    // The trunk mesh near the measurement height is the area-equal 48-gon
    // of radius r(s): mean vertex distance from the axis within 0.1%.
    const Mesh& trunk = scene.meshes[t.trunk_mesh];
    ASSERT_EQ(trunk.part, Part::kTrunk);
    double sum = 0;
    int count = 0;
    for (const Eigen::Vector3f& p : trunk.positions) {
      const Eigen::Vector3d q = p.cast<double>() - t.base;
      const double sa = q.dot(t.axis);
      if (std::abs(sa - t.measurement_height_m) > 0.004) continue;
      sum += (q - sa * t.axis).norm() / t.RadiusAt(sa);
      ++count;
    }
    ASSERT_GT(count, 0);
    const double k = std::sqrt(2 * M_PI / (48 * std::sin(2 * M_PI / 48)));
    EXPECT_NEAR(sum / count, k, 1e-5);
    // Height: the highest wood or leaf vertex above the local plane.
    double top = -1e9, lowest_leaf = 1e9;
    for (const Mesh& m : scene.meshes) {
      if (m.tree != static_cast<int>(i)) continue;
      for (const Eigen::Vector3f& p : m.positions) {
        const double h = t.local_ground.SignedDistance(p.cast<double>());
        top = std::max(top, h);
        if (m.part == Part::kFoliage) lowest_leaf = std::min(lowest_leaf, h);
      }
    }
    EXPECT_NEAR(t.height_m, top, 1e-5);
    EXPECT_GE(t.height_m, s.tree_height_min_m - 0.4);
    EXPECT_LE(t.height_m, s.tree_height_max_m + 0.05);
    // No foliage in the trunk band.
    EXPECT_GT(lowest_leaf, t.measurement_height_m + 0.1);
  }
}

TEST(SynthScene, PlanarGroundGivesExactPlane) {
  GroundModel g;
  g.slope_x = 0.05;
  g.slope_y = -0.02;
  double rms = 1;
  const Plane p = FitLocalGround(g, 1.0, 0.1, 0.5, 0.01, &rms);
  EXPECT_LT(rms, 1e-12);
  EXPECT_NEAR(p.point.z(), 0.05 * 1.0 - 0.02 * 0.1, 1e-12);
  const Eigen::Vector3d n = Eigen::Vector3d(-0.05, 0.02, 1).normalized();
  EXPECT_LT((p.normal - n).norm(), 1e-12);
}

TEST(SynthScene, SameSeedSameSceneOtherSeedOtherScene) {
  const Scene a = BuildScene(SmallConfig());
  const Scene b = BuildScene(SmallConfig());
  ASSERT_EQ(a.meshes.size(), b.meshes.size());
  for (size_t i = 0; i < a.trees.size(); ++i) {
    EXPECT_EQ(a.trees[i].canopy_volume_m3, b.trees[i].canopy_volume_m3);
    EXPECT_EQ(a.trees[i].base, b.trees[i].base);
  }
  SynthConfig other = SmallConfig();
  other.seed = 2;
  const Scene c = BuildScene(other);
  EXPECT_NE(a.trees[0].canopy_volume_m3, c.trees[0].canopy_volume_m3);
}

// The default preset's scene for seed 1 as it was before stakes and
// one-sided coverage existed (values printed by the code of commit fdb2dfe):
// stake_probability 0 draws nothing and adds nothing.
TEST(SynthScene, DefaultPresetSceneIsUnchangedByTheStakeFields) {
  const Scene scene = BuildScene(PresetConfig("default"));
  EXPECT_TRUE(scene.stakes.empty());
  size_t vertices = 0, triangles = 0;
  double sum_x = 0, sum_z = 0;
  for (const Mesh& m : scene.meshes) {
    EXPECT_NE(m.part, Part::kStake);
    vertices += m.positions.size();
    triangles += m.triangles.size();
    for (const Eigen::Vector3f& p : m.positions) {
      sum_x += p.x();
      sum_z += p.z();
    }
  }
  EXPECT_EQ(scene.meshes.size(), 386u);
  EXPECT_EQ(vertices, 236380u);
  EXPECT_EQ(triangles, 317997u);
  EXPECT_NEAR(sum_x, 831019.23793663422, 1e-6);
  EXPECT_NEAR(sum_z, 79768.581158160538, 1e-6);
  EXPECT_NEAR(scene.x_max, 6.9097657180235972, 1e-12);
  ASSERT_EQ(scene.poles.size(), 3u);
  EXPECT_NEAR(scene.poles[1].bottom.x(), 3.4608729344620732, 1e-12);
  EXPECT_NEAR(scene.poles[1].bottom.z(), -0.3321260828187016, 1e-12);
  ASSERT_EQ(scene.trees.size(), 8u);
  EXPECT_NEAR(scene.trees[0].base.z(), -0.013962288064291603, 1e-12);
  EXPECT_NEAR(scene.trees[3].DiameterAtMeasurementHeight(), 0.08216020035860197,
              1e-12);
  EXPECT_NEAR(scene.trees[5].height_m, 2.8801397900168078, 1e-12);
  EXPECT_NEAR(scene.trees[6].canopy_volume_m3, 0.31517708857777899, 1e-12);
  EXPECT_EQ(scene.trees[7].num_leaves, 1321);
}

SynthConfig StakedConfig() {
  SynthConfig c = PresetConfig("default");
  c.scene.stake_probability = 1;
  return c;
}

// Stakes come from their own random stream and are added as extra meshes:
// every other mesh and every tree number stays as without stakes.
TEST(SynthScene, StakesLeaveTheRestOfTheSceneUnchanged) {
  const Scene plain = BuildScene(PresetConfig("default"));
  const Scene staked = BuildScene(StakedConfig());
  ASSERT_EQ(staked.stakes.size(), staked.trees.size());
  ASSERT_EQ(staked.meshes.size(), plain.meshes.size() + staked.stakes.size());
  size_t j = 0;
  for (size_t i = 0; i < staked.meshes.size(); ++i) {
    if (staked.meshes[i].part == Part::kStake) continue;
    ASSERT_LT(j, plain.meshes.size());
    EXPECT_EQ(staked.meshes[i].positions, plain.meshes[j].positions) << i;
    EXPECT_EQ(staked.meshes[i].triangles, plain.meshes[j].triangles) << i;
    ++j;
  }
  for (size_t i = 0; i < plain.trees.size(); ++i) {
    const Tree& a = plain.trees[i];
    const Tree& b = staked.trees[i];
    EXPECT_EQ(a.base, b.base);
    EXPECT_EQ(a.axis, b.axis);
    EXPECT_EQ(a.DiameterAtMeasurementHeight(), b.DiameterAtMeasurementHeight());
    EXPECT_EQ(a.height_m, b.height_m);
    EXPECT_EQ(a.canopy_volume_m3, b.canopy_volume_m3);
    EXPECT_EQ(a.convex_hull_volume_m3, b.convex_hull_volume_m3);
    EXPECT_EQ(a.trunk_mesh, b.trunk_mesh);
  }
}

TEST(SynthScene, StakesStandBesideTheTrunksWithinTheConfiguredRanges) {
  int along = 0, across = 0;
  for (int seed : {1, 2, 3}) {
    SynthConfig c = StakedConfig();
    c.seed = seed;
    const Scene scene = BuildScene(c);
    const SceneConfig& s = scene.config.scene;
    ASSERT_EQ(scene.stakes.size(), scene.trees.size());
    for (size_t i = 0; i < scene.stakes.size(); ++i) {
      const Stake& k = scene.stakes[i];
      SCOPED_TRACE("seed " + std::to_string(seed) + " stake " +
                   std::to_string(i));
      ASSERT_EQ(k.tree, static_cast<int>(i));
      const Tree& t = scene.trees[k.tree];
      EXPECT_GE(2 * k.radius, s.stake_diameter_min_m);
      EXPECT_LE(2 * k.radius, s.stake_diameter_max_m);
      const double height = k.Top().z() - k.base.z();
      EXPECT_GE(height, s.stake_height_min_m - 1e-9);
      EXPECT_LE(height, s.stake_height_max_m + 1e-9);
      EXPECT_NEAR(k.axis.norm(), 1, 1e-12);
      EXPECT_LE(std::acos(k.axis.z()),
                s.stake_tilt_max_deg * M_PI / 180 + 1e-9);
      // From the ground up.
      EXPECT_NEAR(k.base.z(), scene.ground.Height(k.base.x(), k.base.y()),
                  1e-9);
      // Clearance at the measurement height, along or across the row.
      EXPECT_GE(k.clearance, s.stake_offset_min_m);
      EXPECT_LE(k.clearance, s.stake_offset_max_m);
      const Eigen::Vector3d pm = t.AxisPoint(t.measurement_height_m);
      const Eigen::Vector3d ps =
          k.base + (pm.z() - k.base.z()) / k.axis.z() * k.axis;
      const Eigen::Vector2d d = (ps - pm).head<2>();
      EXPECT_NEAR(d.norm() - t.RadiusAt(t.measurement_height_m) - k.radius,
                  k.clearance, 1e-9);
      EXPECT_LT(std::min(std::abs(d.x()), std::abs(d.y())), 1e-9);
      (std::abs(d.x()) > std::abs(d.y()) ? along : across)++;
      // The mesh: a rigid 16-gon at the area-equal radius, 0.1 m into the
      // ground, nowhere inside the trunk.
      ASSERT_GE(k.mesh, 0);
      const Mesh& m = scene.meshes[k.mesh];
      EXPECT_EQ(m.part, Part::kStake);
      EXPECT_EQ(m.material, Material::kStake);
      EXPECT_EQ(m.tree, -1);
      const double area_k =
          std::sqrt(2 * M_PI / (16 * std::sin(2 * M_PI / 16)));
      for (const Eigen::Vector3f& p : m.positions) {
        const Eigen::Vector3d q = p.cast<double>() - k.base;
        const double along_axis = q.dot(k.axis);
        EXPECT_GE(along_axis, -0.1 - 1e-5);
        EXPECT_LE(along_axis, k.length + 1e-5);
        const double r = (q - along_axis * k.axis).norm();
        if (r > 1e-6) {
          EXPECT_NEAR(r, area_k * k.radius, 1e-5);
        }
        const Eigen::Vector3d w = p.cast<double>() - t.base;
        const double st = w.dot(t.axis);
        if (st > -0.08 && st < t.lower_trunk_top_s_m) {
          EXPECT_GT((w - st * t.axis).norm(), t.RadiusAt(st));
        }
      }
    }
  }
  EXPECT_GT(along, 0);
  EXPECT_GT(across, 0);
}

TEST(SynthScene, StakeProbabilityPicksSomeTrees) {
  SynthConfig c = StakedConfig();
  c.scene.num_trees = 20;
  c.scene.stake_probability = 0.5;
  const Scene scene = BuildScene(c);
  EXPECT_GT(scene.stakes.size(), 3u);
  EXPECT_LT(scene.stakes.size(), 17u);
  for (size_t i = 1; i < scene.stakes.size(); ++i) {
    EXPECT_LT(scene.stakes[i - 1].tree, scene.stakes[i].tree);
  }
}

}  // namespace
}  // namespace treemorph::synth
