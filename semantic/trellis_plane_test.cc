#include "semantic/trellis_plane.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "tests/test_support.h"

namespace treemorph {
namespace {

// A row along x with 8 trunks (points at 0.3 m), three sagging wires at
// 0.75 / 1.5 / 2.25 m whose vertical plane is turned by `roll` about the
// row axis (y = y0 + roll * z), depth noise across the row, crowns of leaves
// around the trunk line at 0.8-2.6 m, the ground, and one post.
struct Row {
  std::vector<Eigen::Vector3d> points, trunks;
};

Row MakeRow(double roll, int num_wires, unsigned seed) {
  Row row;
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, 0.004);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const double y0 = 0.02;
  for (int i = 0; i < 8; ++i) row.trunks.emplace_back(1.0 * i, 0.0, 0.3);
  for (int w = 0; w < num_wires; ++w) {
    const double h = 0.75 + 0.75 * w;
    for (double x = -0.5; x <= 7.5; x += 0.004) {
      // Sag between posts 4 m apart.
      const double f = std::fmod(x + 0.5, 4.0) / 4.0;
      const double z = h - 0.06 * 4 * f * (1 - f);
      row.points.emplace_back(x, y0 + roll * z + noise(rng), z + noise(rng));
    }
  }
  for (int i = 0; i < 8;
       ++i) {  // crowns 0.7 m wide, 0.3 m gaps: 20000 leaves each
    for (int k = 0; k < 20000; ++k) {
      const double z = 0.8 + 1.8 * u01(rng);
      row.points.emplace_back(1.0 * i + 0.35 * (2 * u01(rng) - 1),
                              0.4 * (2 * u01(rng) - 1), z);
    }
  }
  for (int k = 0; k < 50000; ++k) {  // ground
    row.points.emplace_back(9 * u01(rng) - 1, 2 * u01(rng) - 1,
                            0.0 + noise(rng));
  }
  for (double z = 0; z < 3.3; z += 0.005) {  // a post at x = 3.5
    for (int a = 0; a < 8; ++a) {
      row.points.emplace_back(3.5 + 0.05 * std::cos(a), 0.05 * std::sin(a), z);
    }
  }
  return row;
}

TEST(TrellisPlaneTest, RecoversTheRollOfTheWirePlane) {
  for (const double roll : {0.0, 0.004, -0.01}) {
    const Row row = MakeRow(roll, 3, 3);
    const TrellisPlane p =
        DetectTrellisPlane(row.points, Eigen::Vector3d::UnitZ(), row.trunks,
                           TrellisPlaneOptions());
    ASSERT_TRUE(p.found) << p.message;
    EXPECT_GT(p.num_wire_points, 200);
    EXPECT_GT(p.height_span_m, 1.0);
    // The normal is (0, 1, -roll) up to sign; the tilt to within 3 sigma
    // of the fit (and 0.5 mrad, the noise's effect at this density).
    Eigen::Vector3d n = p.plane.normal;
    if (n.y() < 0) n = -n;
    const double tilt = -n.z() / n.y();
    EXPECT_NEAR(tilt, roll, std::max(3 * p.tilt_sigma_rad, 5e-4)) << roll;
    EXPECT_LT(p.tilt_sigma_rad, 1e-3);
    EXPECT_NEAR(n.x(), 0.0, 1e-3);
    // The plane passes through the wires.
    const double y_at =
        p.plane.point.y() +
        (-(n.x() * 0) - n.z() * (1.5 - p.plane.point.z())) / n.y();
    EXPECT_NEAR(y_at, 0.02 + roll * 1.5, 0.003);
  }
}

TEST(TrellisPlaneTest, OneWireOrNoTrunksIsNoPlane) {
  const Row one = MakeRow(0.0, 1, 4);
  const TrellisPlane p = DetectTrellisPlane(
      one.points, Eigen::Vector3d::UnitZ(), one.trunks, TrellisPlaneOptions());
  EXPECT_FALSE(p.found);
  EXPECT_NE(p.message.find("height"), std::string::npos) << p.message;
  const TrellisPlane q =
      DetectTrellisPlane(one.points, Eigen::Vector3d::UnitZ(), {one.trunks[0]},
                         TrellisPlaneOptions());
  EXPECT_FALSE(q.found);
  EXPECT_NE(q.message.find("trunks"), std::string::npos) << q.message;
  // Leaves, ground and a post alone: no wire plane.
  Row none = MakeRow(0.0, 0, 5);
  const TrellisPlane r =
      DetectTrellisPlane(none.points, Eigen::Vector3d::UnitZ(), none.trunks,
                         TrellisPlaneOptions());
  EXPECT_FALSE(r.found);
}

TEST(TrellisPlaneTest, OptionsCheckNamesTheField) {
  TrellisPlaneOptions o;
  o.max_height_m = o.min_height_m;
  test::ExpectInvalidArgumentNaming([&] { o.Check(); }, "max_height_m");
}

}  // namespace
}  // namespace treemorph
