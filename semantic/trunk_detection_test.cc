#include "semantic/trunk_detection.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"

namespace treemorph {
namespace {

// A row along +x on a ground sloping 2 % along the row, seen from y = -1.3
// m (the cameras look along +y, 12 degrees down): trunks with a leader in
// foliage, posts that stand 3 m tall, a bamboo stake beside one trunk,
// weeds, and a trunk of the neighbouring row 3.6 m behind. Every object is
// seen as its half shell facing the cameras, with `noise` m of range noise.
struct Scene {
  std::vector<Eigen::Vector3d> points;
  std::vector<Rigid3d> cameras;
  std::vector<Eigen::Vector3d> trunk_base;  // in the row
  std::vector<double> trunk_radius;
  std::vector<Eigen::Vector3d> post_base;
};

double Ground(double x, double y) { return 0.02 * x + 0.01 * y; }

void HalfShell(const Eigen::Vector3d& base, double r, double h0, double h1,
               int n, double noise, std::mt19937* rng,
               std::vector<Eigen::Vector3d>* out) {
  std::uniform_real_distribution<double> ua(-M_PI / 2 * 0.95,
                                            M_PI / 2 * 0.95);
  std::uniform_real_distribution<double> uh(h0, h1);
  std::normal_distribution<double> nz(0, noise);
  for (int i = 0; i < n; ++i) {
    // Facing -y (the cameras): angle 0 points to -y.
    const double a = ua(*rng);
    const double rr = r + nz(*rng);
    out->push_back(base + Eigen::Vector3d(rr * std::sin(a), -rr * std::cos(a),
                                          uh(*rng)));
  }
}

Scene MakeScene(unsigned seed, bool with_stake = true) {
  Scene s;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> n(0, 1);
  const double noise = 0.003;
  // Cameras.
  const double tilt = 12 * M_PI / 180;
  for (double x = -1.0; x <= 8.0; x += 0.1) {
    Eigen::Matrix3d R;
    const Eigen::Vector3d fwd(0, std::cos(tilt), -std::sin(tilt));
    const Eigen::Vector3d right(1, 0, 0);
    const Eigen::Vector3d down = fwd.cross(right);
    R.col(0) = right;
    R.col(1) = down;
    R.col(2) = fwd;
    s.cameras.emplace_back(R, Eigen::Vector3d(x, -1.3, Ground(x, -1.3) + 0.9));
  }
  // Ground and weeds (0-0.2 m), 4 x 9 m.
  for (int i = 0; i < 150000; ++i) {
    const double x = -1.5 + 10 * u(rng), y = -1.0 + 2.0 * u(rng);
    const double w = u(rng) < 0.15 ? 0.2 * u(rng) : 0.0;
    s.points.emplace_back(x, y, Ground(x, y) + w + noise * n(rng));
  }
  // Trunks at irregular spacing; posts between trees 1-2 and 4-5.
  double x = 0;
  for (int t = 0; t < 6; ++t) {
    const double r = 0.02 + 0.025 * u(rng);
    const double y = 0.03 * n(rng);
    const Eigen::Vector3d base(x, y, Ground(x, y));
    s.trunk_base.push_back(base);
    s.trunk_radius.push_back(r);
    HalfShell(base, r, 0.0, 0.65, 4000, noise, &rng, &s.points);
    // The leader: thin and tapering, seen through leaves, smeared.
    for (int i = 0; i < 1500; ++i) {
      const double h = 0.65 + 1.6 * u(rng);
      const double rl = std::max(0.005, r * (1 - (h - 0.65) / 1.8));
      const double a = (u(rng) - 0.5) * M_PI;
      const double rr = rl + 0.012 * n(rng);
      s.points.push_back(base + Eigen::Vector3d(rr * std::sin(a),
                                                -rr * std::cos(a), h));
    }
    // Foliage: a diffuse blob.
    for (int i = 0; i < 6000; ++i) {
      const Eigen::Vector3d p(0.45 * (2 * u(rng) - 1), 0.4 * (2 * u(rng) - 1),
                              0.7 + 1.6 * u(rng));
      s.points.push_back(base + p);
    }
    if (with_stake && t == 2) {
      // A bamboo stake (r 9 mm) 6 cm beside the trunk's surface.
      const Eigen::Vector3d sb(x + r + 0.06 + 0.009, y, Ground(x + r + 0.07, y));
      HalfShell(sb, 0.009, 0.0, 1.5, 2500, noise, &rng, &s.points);
    }
    if (t == 1 || t == 4) {
      const double px = x + 0.45;
      const Eigen::Vector3d pb(px, 0, Ground(px, 0));
      s.post_base.push_back(pb);
      HalfShell(pb, 0.05, 0.0, 3.0, 20000, noise, &rng, &s.points);
    }
    x += 0.8 + 0.4 * u(rng);
  }
  // The neighbouring row's trunk, far behind.
  const Eigen::Vector3d nb(3.0, 3.6, Ground(3.0, 3.6));
  HalfShell(nb, 0.035, 0.0, 0.65, 2000, noise, &rng, &s.points);
  return s;
}

TEST(TrunkDetection, FindsEveryTrunkAndTellsPostsStakesAndWeedsApart) {
  for (unsigned seed : {1u, 2u, 3u}) {
    SCOPED_TRACE(seed);
    const Scene s = MakeScene(seed);
    TrunkDetectionReport rep;
    const std::vector<DetectedStem> stems =
        DetectTrunksInPoints(s.points, s.cameras, TrunkDetectionOptions(),
                             &rep);
    EXPECT_TRUE(rep.message.empty()) << rep.message;
    // Up is the ground normal, the row direction the cameras' right (+x).
    EXPECT_GT(rep.up.dot(Eigen::Vector3d(-0.02, -0.01, 1).normalized()),
              std::cos(0.01));
    EXPECT_GT(rep.row_direction.x(), 0.999);
    std::vector<const DetectedStem*> trunks, posts;
    for (const DetectedStem& d : stems) {
      (d.kind == StemKind::kPost ? posts : trunks).push_back(&d);
    }
    ASSERT_EQ(trunks.size(), s.trunk_base.size());
    ASSERT_EQ(posts.size(), s.post_base.size());
    // In order along the row; each within 1 cm of its base (a half shell
    // of 4000 points with 3 mm noise fixes the axis to ~1 mm), radius
    // within 3 mm.
    for (size_t i = 0; i < trunks.size(); ++i) {
      const Eigen::Vector3d e = trunks[i]->base - s.trunk_base[i];
      EXPECT_LT(e.head<2>().norm(), 0.01) << "trunk " << i;
      EXPECT_LT(std::abs(e.z()), 0.02) << "trunk " << i;
      EXPECT_NEAR(trunks[i]->cylinder.radius, s.trunk_radius[i], 0.003);
      if (i > 0) EXPECT_GT(trunks[i]->along_row_m, trunks[i - 1]->along_row_m);
    }
    for (size_t i = 0; i < posts.size(); ++i) {
      EXPECT_LT((posts[i]->base - s.post_base[i]).head<2>().norm(), 0.01);
      EXPECT_GE(posts[i]->post_test.support, 0.8);
    }
    // The stake is too thin and the neighbouring row outside the corridor.
    EXPECT_GE(rep.rejected["outside_row"], 1);
  }
}

TEST(TrunkDetection, EmptyAndPostOnlySidesGiveAStatusNotAnError) {
  TrunkDetectionReport rep;
  EXPECT_TRUE(DetectTrunksInPoints({}, {}, TrunkDetectionOptions(), &rep)
                  .empty());
  EXPECT_FALSE(rep.message.empty());
  // Only ground: no stem, a message.
  Scene s = MakeScene(4);
  std::vector<Eigen::Vector3d> ground;
  for (const auto& p : s.points) {
    if (p.z() - Ground(p.x(), p.y()) < 0.05) ground.push_back(p);
  }
  EXPECT_TRUE(DetectTrunksInPoints(ground, s.cameras, TrunkDetectionOptions(),
                                   &rep)
                  .empty());
  EXPECT_FALSE(rep.message.empty());
}

TEST(TrunkDetection, OptionsCheckNamesTheField) {
  TrunkDetectionOptions o;
  o.band_top_m = o.band_bottom_m;
  try {
    o.Check();
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("band_top_m"), std::string::npos);
  }
  o = TrunkDetectionOptions();
  o.post_min_support = 0;
  EXPECT_THROW(o.Check(), std::invalid_argument);
}

TEST(TrunkDetection, DetectionsRoundTripAndBadFilesNameThemselves) {
  const Scene s = MakeScene(5);
  SideTrunkDetections d;
  d.side = "front";
  d.stems = DetectTrunksInPoints(s.points, s.cameras, TrunkDetectionOptions(),
                                 &d.report);
  ASSERT_FALSE(d.stems.empty());
  const std::string dir = ::testing::TempDir();
  const std::string path = dir + "/trunk_detections_test.json";
  WriteTrunkDetections(path, d);
  const SideTrunkDetections r = ReadTrunkDetections(path);
  ASSERT_EQ(r.stems.size(), d.stems.size());
  for (size_t i = 0; i < r.stems.size(); ++i) {
    EXPECT_EQ(r.stems[i].kind, d.stems[i].kind);
    EXPECT_NEAR(r.stems[i].cylinder.radius, d.stems[i].cylinder.radius, 1e-9);
    EXPECT_NEAR(r.stems[i].along_row_m, d.stems[i].along_row_m, 1e-9);
  }
  WriteStringAtomically(path, "{\"side\": \"front\", \"stems\": 3}");
  try {
    ReadTrunkDetections(path);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("trunk_detections_test.json"),
              std::string::npos);
  }
}

}  // namespace
}  // namespace treemorph
