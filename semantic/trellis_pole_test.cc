#include "semantic/trellis_pole.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "tests/test_support.h"

namespace treemorph {
namespace {

// A row seen from one side (cameras on the line y = -1.3, z in 0.9-2.6):
// trunks at x = 0, 1, 2, 3 (visible below the crowns, 0-0.7 m), crowns of
// leaf points (uniform in ellipsoids 0.45 x 0.4 x 0.6 m around z = 1.4),
// a ground with weeds, and optionally a pole between trees 1 and 2. Every
// point carries Gaussian noise along its ray from the nearest camera
// (sigma growing with depth as a stereo camera's). The visible surfaces
// are those facing the cameras (half-shells).
struct RowCloud {
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector3d> trunk_points;
};

Eigen::Vector3d Noisy(const Eigen::Vector3d& x, std::mt19937_64& rng) {
  const Eigen::Vector3d cam(x.x(), -1.3, std::clamp(x.z(), 0.9, 2.6));
  const Eigen::Vector3d ray = (x - cam).normalized();
  const double z = (x - cam).norm();
  std::normal_distribution<double> n(0, 0.0025 * z * z);
  return x + n(rng) * ray;
}

RowCloud MakeRow(bool with_pole, const Eigen::Vector3d& pole_axis,
                 double pole_radius, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  RowCloud c;
  for (int i = 0; i < 4; ++i) {
    const Eigen::Vector3d base(i, 0, 0);
    c.trunk_points.push_back(base + Eigen::Vector3d(0, 0, 0.3));
    for (int k = 0; k < 3000; ++k) {  // trunk half-shell, r 3.5 cm
      const double a = M_PI * (u(rng) - 1.0);  // facing -y
      const Eigen::Vector3d x =
          base + Eigen::Vector3d(0.035 * std::cos(a), 0.035 * std::sin(a),
                                 0.7 * u(rng));
      c.points.push_back(Noisy(x, rng));
    }
    for (int k = 0; k < 40000; ++k) {  // crown leaves
      Eigen::Vector3d d(2 * u(rng) - 1, 2 * u(rng) - 1, 2 * u(rng) - 1);
      if (d.norm() > 1) continue;
      const Eigen::Vector3d x =
          base + Eigen::Vector3d(0.45 * d.x(), 0.4 * d.y(), 1.4 + 0.6 * d.z());
      c.points.push_back(Noisy(x, rng));
    }
  }
  for (int k = 0; k < 60000; ++k) {  // ground and weeds
    const Eigen::Vector3d x(-1.5 + 6 * u(rng), -1 + 2 * u(rng),
                            u(rng) < 0.2 ? 0.12 * u(rng) : 0.0);
    c.points.push_back(Noisy(x, rng));
  }
  if (with_pole) {
    const Eigen::Vector3d foot(1.5, 0.02, 0);
    Eigen::Vector3d e1 = pole_axis.cross(Eigen::Vector3d::UnitX()).normalized();
    if (e1.y() > 0) e1 = -e1;  // towards the cameras
    const Eigen::Vector3d e2 = pole_axis.cross(e1);
    for (int k = 0; k < 15000; ++k) {
      const double a = M_PI * (u(rng) - 0.5);  // the half facing -y
      const Eigen::Vector3d x = foot + 3.0 * u(rng) * pole_axis +
                                pole_radius * (std::cos(a) * e1 + std::sin(a) * e2);
      // Hidden inside the crowns' dense part (beyond the paper's gaps).
      if (std::abs(x.x() - 1.5) < 0.1 && x.z() > 1.2 && x.z() < 1.6 &&
          u(rng) < 0.7) {
        continue;
      }
      c.points.push_back(Noisy(x, rng));
    }
  }
  return c;
}

double AngleMrad(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), std::abs(a.dot(b))) * 1e3;
}

TEST(TrellisPole, FindsATiltedPoleAmongCrownsAndTrunks) {
  for (const double tilt_deg : {0.0, 2.0, 4.0}) {
    const Eigen::Vector3d axis =
        (Eigen::AngleAxisd(tilt_deg * M_PI / 180, Eigen::Vector3d(1, 1, 0).normalized()) *
         Eigen::Vector3d::UnitZ());
    const RowCloud c = MakeRow(true, axis, 0.05, 3 + static_cast<int>(tilt_deg));
    PoleDetectionReport rep;
    const auto poles = DetectTrellisPoles(c.points, Eigen::Vector3d(0.01, 0, 1),
                                          c.trunk_points, {}, &rep);
    ASSERT_EQ(poles.size(), 1u) << tilt_deg << " candidates " << rep.num_candidates;
    const PoleObject& p = poles[0];
    EXPECT_EQ(p.id, "P-01");
    // ~13k points over 3 m with ~5 mm noise: the axis to well under a
    // milliradian, the radius to a few millimetres (half-shell, Huber).
    EXPECT_LT(AngleMrad(p.cylinder.axis, axis), 1.0) << tilt_deg;
    EXPECT_GT(p.cylinder.axis.z(), 0);
    EXPECT_NEAR(p.cylinder.radius, 0.05, 0.003);
    // The axis passes through the true foot line.
    const Eigen::Vector3d d = p.cylinder.point - Eigen::Vector3d(1.5, 0.02, 0);
    EXPECT_LT((d - d.dot(axis) * axis).norm(), 0.004);
    EXPECT_GT(p.height_max - p.height_min, 2.7);
    EXPECT_GT(p.coverage, 0.8);
    EXPECT_LT(p.rms_m, 0.01);
  }
}

TEST(TrellisPole, NoPoleInCrownsTrunksAndGround) {
  const RowCloud c = MakeRow(false, Eigen::Vector3d::UnitZ(), 0.05, 5);
  PoleDetectionReport rep;
  const auto poles = DetectTrellisPoles(c.points, Eigen::Vector3d::UnitZ(),
                                        c.trunk_points, {}, &rep);
  EXPECT_TRUE(poles.empty()) << poles.size();
  EXPECT_GT(rep.num_points, 0);
}

TEST(TrellisPole, ThickPolesBeyondTheRadiusBoundAreNotPoles) {
  const RowCloud c = MakeRow(true, Eigen::Vector3d::UnitZ(), 0.15, 6);
  const auto poles = DetectTrellisPoles(c.points, Eigen::Vector3d::UnitZ(),
                                        c.trunk_points, {});
  EXPECT_TRUE(poles.empty()) << poles[0].cylinder.radius;
}

TEST(TrellisPole, NeedsTwoTrunksForTheRowLine) {
  const RowCloud c = MakeRow(true, Eigen::Vector3d::UnitZ(), 0.05, 7);
  PoleDetectionReport rep;
  EXPECT_TRUE(DetectTrellisPoles(c.points, Eigen::Vector3d::UnitZ(),
                                 {c.trunk_points[0]}, {}, &rep)
                  .empty());
  EXPECT_NE(rep.message.find("two trunks"), std::string::npos);
  EXPECT_TRUE(DetectTrellisPoles({}, Eigen::Vector3d::UnitZ(), c.trunk_points,
                                 {}, &rep)
                  .empty());
}

TEST(TrellisPole, OptionsCheckNamesTheField) {
  PoleDetectionOptions o;
  o.max_radius_m = o.min_radius_m;
  test::ExpectInvalidArgumentNaming([&] { o.Check(); }, "max_radius_m");
  PoleDetectionOptions l;
  l.min_length_m = 0.05;
  test::ExpectInvalidArgumentNaming([&] { l.Check(); }, "min_length_m");
  PoleDetectionOptions c;
  c.min_coverage = 1.5;
  test::ExpectInvalidArgumentNaming([&] { c.Check(); }, "min_coverage");
  PoleDetectionOptions s;
  s.slab_m = 1e-5;
  EXPECT_THROW(DetectTrellisPoles({}, Eigen::Vector3d::UnitZ(), {}, s),
               std::invalid_argument);
}

}  // namespace
}  // namespace treemorph
