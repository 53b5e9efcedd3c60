#include "merge/initial_transform.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>

#include "colmap_ext/error.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

constexpr double kDeg = M_PI / 180.0;

Eigen::Matrix3d RandomRotation(std::mt19937_64& rng, double max_angle = M_PI) {
  std::normal_distribution<double> n(0, 1);
  std::uniform_real_distribution<double> u(0, max_angle);
  Eigen::Vector3d axis(n(rng), n(rng), n(rng));
  return Eigen::AngleAxisd(u(rng), axis.normalized()).toRotationMatrix();
}

Rigid3d RandomRigid(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-20, 20);
  return Rigid3d(RandomRotation(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)));
}

Eigen::Vector3d Perturb(const Eigen::Vector3d& axis, double sigma_rad,
                        std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, sigma_rad);
  return (Eigen::AngleAxisd(n(rng), Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(n(rng), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(n(rng), Eigen::Vector3d::UnitZ()) * axis)
      .normalized();
}

struct SceneSpec {
  int num_trees = 5;
  bool row = true;                // trees on a line, near-vertical trunks
  double max_tilt_deg = 5.0;      // trunk tilt (row)
  double sigma_axis_deg = 0.0;    // noise on fitted axes and normals
  double sigma_position_m = 0.0;  // noise on fitted origins
  bool flip_back_signs = false;   // store some back axes/normals flipped
  bool vertical = false;          // every axis and normal exactly up (row)
  uint64_t seed = 7;
};

struct Scene {
  SideSemantics front, back;
  Rigid3d front_from_back;                        // truth
  std::vector<Eigen::Vector3d> tree_points_back;  // trunk points, back frame
};

// Trees in a row frame W (x along the row, z up); front and back frames are
// random rigid transforms of W. Each side fits its own origin somewhere on
// the axis and its own ground point somewhere on the plane.
Scene MakeScene(const SceneSpec& spec) {
  std::mt19937_64 rng(spec.seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> np(0, spec.sigma_position_m);
  const Rigid3d front_from_w = RandomRigid(rng);
  const Rigid3d back_from_w = RandomRigid(rng);
  Scene s;
  s.front.side = "front";
  s.back.side = "back";
  s.front_from_back = front_from_w * back_from_w.Inverse();
  for (int i = 0; i < spec.num_trees; ++i) {
    char id[16];
    std::snprintf(id, sizeof(id), "T-%02d", i + 1);
    Eigen::Vector3d base, axis, normal;
    if (spec.row) {
      base = Eigen::Vector3d(1.0 * i + 0.2 * u(rng), 0.05 * u(rng),
                             0.03 * i + 0.02 * u(rng));
      axis =
          Perturb(Eigen::Vector3d::UnitZ(), spec.max_tilt_deg * kDeg / 2, rng);
      normal = Perturb(Eigen::Vector3d::UnitZ(), 2 * kDeg, rng);
      if (spec.vertical) {  // exactly up, bases exactly on one line
        axis = normal = Eigen::Vector3d::UnitZ();
        base = Eigen::Vector3d(1.0 * i, 0.0, 0.03 * i);
      }
    } else {
      base = Eigen::Vector3d(3 * u(rng), 3 * u(rng), 3 * u(rng));
      axis = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
      normal = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
      if (normal.dot(axis) < 0) normal = -normal;
    }
    const double radius = 0.03 + 0.01 * u(rng);
    const Eigen::Vector3d point_w = base + 0.3 * axis;
    for (int side = 0; side < 2; ++side) {
      const Rigid3d& from_w = side == 0 ? front_from_w : back_from_w;
      SideSemantics& sem = side == 0 ? s.front : s.back;
      const Eigen::Matrix3d r = from_w.RotationMatrix();
      TrunkObject t;
      t.tree_id = id;
      // Origin anywhere along the axis (each side fits its own).
      const Eigen::Vector3d origin_w = point_w + 0.1 * u(rng) * axis;
      t.cylinder.point =
          from_w * origin_w + Eigen::Vector3d(np(rng), np(rng), np(rng));
      t.cylinder.axis = Perturb(r * axis, spec.sigma_axis_deg * kDeg, rng);
      t.cylinder.radius = radius;
      t.measurement_height_m = 0.3;
      GroundObject g;
      g.tree_id = id;
      Eigen::Vector3d in_plane = normal.unitOrthogonal();
      in_plane = Eigen::AngleAxisd(M_PI * u(rng), normal) * in_plane;
      g.plane.point = from_w * (base + 0.3 * in_plane) +
                      Eigen::Vector3d(np(rng), np(rng), np(rng));
      g.plane.normal = Perturb(r * normal, spec.sigma_axis_deg * kDeg, rng);
      g.t_s = 0.02;
      if (side == 1 && spec.flip_back_signs && i % 2 == 0) {
        t.cylinder.axis = -t.cylinder.axis;
        g.plane.normal = -g.plane.normal;
      }
      if (side == 1) s.tree_points_back.push_back(from_w * point_w);
      sem.trunks.push_back(t);
      sem.grounds.push_back(g);
    }
  }
  return s;
}

double RotationErrorDeg(const Rigid3d& a, const Rigid3d& b) {
  return Eigen::AngleAxisd(a.RotationMatrix() * b.RotationMatrix().transpose())
             .angle() /
         kDeg;
}

double MaxPointError(const Scene& s, const Rigid3d& est) {
  double m = 0;
  for (const auto& p : s.tree_points_back) {
    m = std::max(m, (est * p - s.front_from_back * p).norm());
  }
  return m;
}

TEST(InitialTransform, LinearSystemIsSatisfiedByTheTruth) {
  for (bool row : {false, true}) {
    SceneSpec spec;
    spec.row = row;
    spec.num_trees = 6;
    const Scene s = MakeScene(spec);
    std::vector<LineCorrespondence> trunks;
    std::vector<PlaneCorrespondence> grounds;
    CollectCorrespondences(s.front, s.back, {}, &trunks, &grounds, nullptr);
    ASSERT_EQ(trunks.size(), 6u);
    ASSERT_EQ(grounds.size(), 6u);
    Eigen::MatrixXd a;
    Eigen::VectorXd b;
    BuildLinearSystem(trunks, grounds, &a, &b);
    EXPECT_EQ(a.rows(), 6 * 6 + 4 * 6);
    EXPECT_EQ(a.cols(), 12);
    const Eigen::Matrix3d r = s.front_from_back.RotationMatrix();
    Eigen::VectorXd x(12);
    x << r.col(0), r.col(1), r.col(2), s.front_from_back.translation;
    EXPECT_LT((a * x - b).cwiseAbs().maxCoeff(), 1e-9);
    // A wrong transform does not satisfy it.
    x(9) += 0.01;
    EXPECT_GT((a * x - b).cwiseAbs().maxCoeff(), 1e-4);
  }
}

TEST(InitialTransform, LinearSystemMatchesThePrintedRows) {
  // One trunk and one ground with distinct numbers; rows compared with the
  // paper's printed matrix entry by entry.
  LineCorrespondence t{
      "T", {0.1, 0.2, 0.97}, {1, 2, 3}, {0.3, -0.1, 0.95}, {4, 5, 6}};
  PlaneCorrespondence g{
      "T", {0.05, 0.1, 0.99}, {7, 8, 9}, {-0.2, 0.1, 0.97}, {10, 11, 12}};
  Eigen::MatrixXd a;
  Eigen::VectorXd b;
  BuildLinearSystem({t}, {g}, &a, &b);
  ASSERT_EQ(a.rows(), 10);
  const auto& n = t.back_axis;
  const auto& np = t.front_axis;
  const auto& o = t.back_origin;
  const auto& op = t.front_origin;
  // Row 1: n1 0 0 n2 0 0 n3 0 0 0 0 0.
  Eigen::RowVectorXd r1(12);
  r1 << n[0], 0, 0, n[1], 0, 0, n[2], 0, 0, 0, 0, 0;
  EXPECT_LT((a.row(0) - r1).norm(), 1e-15);
  // Row 7: 0 -n'3 o1  n'2 o1  0 -n'3 o2  n'2 o2  0 -n'3 o3  n'2 o3  0 -n'3 n'2.
  Eigen::RowVectorXd r7(12);
  r7 << 0, -np[2] * o[0], np[1] * o[0], 0, -np[2] * o[1], np[1] * o[1], 0,
      -np[2] * o[2], np[1] * o[2], 0, -np[2], np[1];
  EXPECT_LT((a.row(6) - r7).norm(), 1e-15);
  EXPECT_NEAR(b(6), np[1] * op[2] - np[2] * op[1], 1e-15);
  // Row 8 and 9.
  Eigen::RowVectorXd r8(12), r9(12);
  r8 << np[2] * o[0], 0, -np[0] * o[0], np[2] * o[1], 0, -np[0] * o[1],
      np[2] * o[2], 0, -np[0] * o[2], np[2], 0, -np[0];
  r9 << -np[1] * o[0], np[0] * o[0], 0, -np[1] * o[1], np[0] * o[1], 0,
      -np[1] * o[2], np[0] * o[2], 0, -np[1], np[0], 0;
  EXPECT_LT((a.row(7) - r8).norm(), 1e-15);
  EXPECT_LT((a.row(8) - r9).norm(), 1e-15);
  EXPECT_NEAR(b(7), np[2] * op[0] - np[0] * op[2], 1e-15);
  EXPECT_NEAR(b(8), np[0] * op[1] - np[1] * op[0], 1e-15);
  // Row 10 (Eq. (7)).
  const auto& pn = g.front_normal;
  const auto& po = g.back_origin;
  Eigen::RowVectorXd r10(12);
  r10 << pn[0] * po[0], pn[1] * po[0], pn[2] * po[0], pn[0] * po[1],
      pn[1] * po[1], pn[2] * po[1], pn[0] * po[2], pn[1] * po[2], pn[2] * po[2],
      pn[0], pn[1], pn[2];
  EXPECT_LT((a.row(9) - r10).norm(), 1e-15);
  EXPECT_NEAR(b(9), pn.dot(g.front_origin), 1e-15);
  // Rows 4-6: the ground normal's Eq. (5) rows; b = n'.
  EXPECT_NEAR(a(4, 1), g.back_normal[0], 0);
  EXPECT_NEAR(a(4, 4), g.back_normal[1], 0);
  EXPECT_NEAR(a(4, 7), g.back_normal[2], 0);
  EXPECT_NEAR(b(4), g.front_normal[1], 0);
}

TEST(InitialTransform, RecoversKnownTransformExactlyWithoutNoise) {
  for (int trees = 3; trees <= 6; ++trees) {
    for (bool row : {false, true}) {
      SceneSpec spec;
      spec.num_trees = trees;
      spec.row = row;
      spec.seed = 100 + trees;
      const Scene s = MakeScene(spec);
      const InitialTransformResult r =
          EstimateInitialTransform(s.front, s.back);
      ASSERT_TRUE(r.ok()) << r.message;
      EXPECT_LT(RotationErrorDeg(r.front_from_back, s.front_from_back), 1e-6);
      EXPECT_LT(MaxPointError(s, r.front_from_back), 1e-7);
      EXPECT_TRUE(r.rejected.empty());
      for (const auto& c : r.residuals) {
        EXPECT_LT(c.distance_m, 1e-7) << c.tree_id;
        EXPECT_LT(c.angle_deg, 1e-5) << c.tree_id;
      }
      if (!row) {
        // General directions: A has full rank and the paper's linear start
        // alone is already exact.
        EXPECT_EQ(r.report.linear_rank, 12);
      }
    }
  }
}

TEST(InitialTransform, RowGeometryMakesTheLinearSystemRankDeficient) {
  // Exactly vertical trunks and grounds on a line: the 12 unknowns of A x = b
  // are not determined (rank 8 + the collinear positions), the rigid
  // transform is; the report says so.
  SceneSpec spec;
  spec.num_trees = 5;
  spec.vertical = true;
  const Scene s = MakeScene(spec);
  const InitialTransformResult r = EstimateInitialTransform(s.front, s.back);
  EXPECT_LT(r.report.linear_rank, 12);
  EXPECT_EQ(r.report.linear_singular_values.size(), 12);
  ASSERT_TRUE(r.ok()) << r.message;
  EXPECT_LT(MaxPointError(s, r.front_from_back), 1e-7);
}

TEST(InitialTransform, WithinNoiseDerivedTolerance) {
  const double sigma_axis_deg = 0.5, sigma_pos = 0.002;
  for (int trees : {3, 6, 12}) {
    SceneSpec spec;
    spec.num_trees = trees;
    spec.sigma_axis_deg = sigma_axis_deg;
    spec.sigma_position_m = sigma_pos;
    spec.seed = 11 + trees;
    const Scene s = MakeScene(spec);
    const InitialTransformResult r = EstimateInitialTransform(s.front, s.back);
    ASSERT_TRUE(r.ok()) << r.message;
    EXPECT_TRUE(r.rejected.empty()) << r.rejected.size();
    // Rotation: the axes' noise (sqrt 2 per pair of sides, 3 components
    // of each of 2N directions) bounds the tilt; 5 sigma margin.
    const double sigma_rot_deg =
        sigma_axis_deg * std::sqrt(2.0) / std::sqrt(2.0 * trees) +
        sigma_pos * std::sqrt(2.0) / (trees - 1.0) / kDeg;
    EXPECT_LT(RotationErrorDeg(r.front_from_back, s.front_from_back),
              5 * sigma_rot_deg);
    // Position error at the trees: position noise plus the lever arm
    // (row length) of the rotation error, 5 sigma.
    const double tol =
        5 * (sigma_pos * std::sqrt(2.0) + sigma_rot_deg * kDeg * trees);
    EXPECT_LT(MaxPointError(s, r.front_from_back), tol) << trees;
    EXPECT_GT(r.report.sigma_distance_m, 0.0);
    EXPECT_LT(r.report.sigma_distance_m, 10 * sigma_pos);
  }
}

TEST(InitialTransform, MinimumOfTwoTrunksAndOneGround) {
  SceneSpec spec;
  spec.num_trees = 2;
  Scene s = MakeScene(spec);
  s.front.grounds.resize(1);
  const InitialTransformResult r = EstimateInitialTransform(s.front, s.back);
  ASSERT_TRUE(r.ok()) << r.message;
  EXPECT_LT(MaxPointError(s, r.front_from_back), 1e-7);
  EXPECT_EQ(r.report.num_trunk_pairs, 2u);
  EXPECT_EQ(r.report.num_ground_pairs, 1u);
}

TEST(InitialTransform, FewerThanTheMinimumFailsWithAClearMessage) {
  SceneSpec spec;
  spec.num_trees = 3;
  {
    Scene s = MakeScene(spec);
    s.back.trunks.resize(1);  // one trunk seen from both sides
    const auto r = EstimateInitialTransform(s.front, s.back);
    EXPECT_EQ(r.status, InitialTransformStatus::kInsufficient);
    EXPECT_NE(r.message.find("at least two trunks and one local ground"),
              std::string::npos);
    EXPECT_NE(r.message.find("found 1 trunk(s) and 3 ground(s)"),
              std::string::npos)
        << r.message;
  }
  {
    Scene s = MakeScene(spec);
    s.back.grounds.clear();
    const auto r = EstimateInitialTransform(s.front, s.back);
    EXPECT_EQ(r.status, InitialTransformStatus::kInsufficient);
    EXPECT_NE(r.message.find("0 ground(s)"), std::string::npos) << r.message;
  }
  {
    // Trunks whose status is not ok do not count.
    Scene s = MakeScene(spec);
    s.front.trunks[0].status = "fit_failed";
    s.front.trunks[1].status = "fit_failed";
    EXPECT_EQ(EstimateInitialTransform(s.front, s.back).status,
              InitialTransformStatus::kInsufficient);
  }
}

TEST(InitialTransform, DegenerateGeometryIsDetected) {
  // Two trunks on the same line: the rotation about that line is free.
  SceneSpec spec;
  spec.num_trees = 2;
  Scene s = MakeScene(spec);
  for (SideSemantics* side : {&s.front, &s.back}) {
    side->trunks[1].cylinder = side->trunks[0].cylinder;
    side->trunks[1].cylinder.point += 0.2 * side->trunks[0].cylinder.axis;
    side->grounds.resize(1);
    // A ground perpendicular to that line does not fix the rotation either.
    side->grounds[0].plane.normal = side->trunks[0].cylinder.axis;
  }
  const auto r = EstimateInitialTransform(s.front, s.back);
  EXPECT_EQ(r.status, InitialTransformStatus::kDegenerate);
  EXPECT_NE(r.message.find("degenerate geometry"), std::string::npos);
  EXPECT_LT(r.report.rigid_singular_values(5),
            1e-6 * r.report.rigid_singular_values(0));
}

TEST(InitialTransform, SwappedTreeIdIsDetectedAndExcluded) {
  SceneSpec spec;
  spec.num_trees = 6;
  spec.sigma_axis_deg = 0.3;
  spec.sigma_position_m = 0.002;
  Scene s = MakeScene(spec);
  std::swap(s.back.trunks[2].tree_id, s.back.trunks[3].tree_id);
  const auto r = EstimateInitialTransform(s.front, s.back);
  ASSERT_TRUE(r.ok()) << r.message;
  ASSERT_EQ(r.rejected.size(), 2u) << r.report.ToString();
  EXPECT_EQ(r.rejected[0], "trunk:T-03");
  EXPECT_EQ(r.rejected[1], "trunk:T-04");
  for (const auto& c : r.residuals) {
    if (c.kind == "trunk" && (c.tree_id == "T-03" || c.tree_id == "T-04")) {
      EXPECT_FALSE(c.inlier);
      EXPECT_GT(c.distance_m, 0.5);  // trees are ~1 m apart
      EXPECT_NE(c.reason.find("wrong correspondence"), std::string::npos);
    } else {
      EXPECT_TRUE(c.inlier) << c.kind << " " << c.tree_id;
    }
  }
  EXPECT_LT(MaxPointError(s, r.front_from_back), 0.02);

  // Without the robust stage the swap is absorbed into a worse transform.
  InitialTransformOptions plain;
  plain.robust = false;
  const auto p = EstimateInitialTransform(s.front, s.back, plain);
  EXPECT_GT(MaxPointError(s, p.front_from_back),
            3 * MaxPointError(s, r.front_from_back));
}

TEST(InitialTransform, AxisSignsAreOrientedByTheGround) {
  SceneSpec spec;
  spec.num_trees = 4;
  spec.flip_back_signs = true;
  const Scene s = MakeScene(spec);
  const auto r = EstimateInitialTransform(s.front, s.back);
  ASSERT_TRUE(r.ok()) << r.message;
  EXPECT_LT(MaxPointError(s, r.front_from_back), 1e-7);
  EXPECT_EQ(r.report.flipped.size(), 4u);  // 2 trunks + 2 grounds

  // Every normal flipped the same way (a "down" frame): still oriented.
  Scene d = MakeScene(spec);
  for (auto& g : d.back.grounds) g.plane.normal = -g.plane.normal;
  for (auto& t : d.back.trunks) t.cylinder.axis = -t.cylinder.axis;
  const auto rd = EstimateInitialTransform(d.front, d.back);
  ASSERT_TRUE(rd.ok()) << rd.message;
  EXPECT_LT(MaxPointError(d, rd.front_from_back), 1e-7);
}

// Trunk axes that lean towards their own side's camera (as the short
// annotated bands do, bench/RESULTS.md) tilt the initial transformation;
// two trellis poles seen by both sides set the tilt back. Known answer: the
// truth of MakeScene.
TEST(InitialTransform, PolesSetTheTiltThatBiasedTrunkAxesMiss) {
  SceneSpec spec;
  spec.num_trees = 6;
  spec.vertical = true;
  spec.seed = 21;
  Scene s = MakeScene(spec);
  // The bias, in each side's own frame: a turn about the row direction (the
  // line through the trunks), opposite on the two sides.
  const double bias = 0.015;  // rad, towards each side's camera
  for (SideSemantics* sem : {&s.front, &s.back}) {
    const Eigen::Vector3d row =
        (sem->trunks.back().cylinder.point - sem->trunks.front().cylinder.point)
            .normalized();
    const double sign = sem == &s.front ? 1.0 : -1.0;
    for (auto& t : sem->trunks) {
      t.cylinder.axis = Eigen::AngleAxisd(sign * bias, row) * t.cylinder.axis;
    }
  }
  // Two poles between the trees, 3 m long, leaning 2 degrees along the row
  // (end posts lean outwards), in the back frame; the front sees the same.
  const Eigen::Vector3d up_b = s.back.grounds[0].plane.normal;
  const Eigen::Vector3d row_b = (s.back.trunks.back().cylinder.point -
                                 s.back.trunks.front().cylinder.point)
                                    .normalized();
  const Eigen::Vector3d across_b = up_b.cross(row_b);
  for (int k = 0; k < 2; ++k) {
    const Eigen::Vector3d axis_b =
        (Eigen::AngleAxisd((k == 0 ? 2.0 : -2.0) * kDeg, across_b) * up_b)
            .normalized();
    const Eigen::Vector3d point_b =
        s.back.trunks[1 + 3 * k].cylinder.point + 0.5 * row_b + 1.2 * up_b;
    PoleObject pb;
    pb.id = k == 0 ? "P-02" : "P-01";  // the sides number them differently
    pb.cylinder.point = point_b;
    pb.cylinder.axis = axis_b;
    pb.cylinder.radius = 0.05;
    pb.height_min = -1.3;
    pb.height_max = 1.7;
    s.back.poles.push_back(pb);
    PoleObject pf = pb;
    pf.id = k == 0 ? "P-01" : "P-02";
    pf.cylinder.axis = s.front_from_back.RotationMatrix() * axis_b;
    // Each side's point anywhere on the axis (its own inliers' centroid).
    pf.cylinder.point = s.front_from_back * point_b + 0.2 * pf.cylinder.axis;
    s.front.poles.push_back(pf);
  }
  const auto tilt_mrad = [&](const InitialTransformResult& r) {
    return RotationErrorDeg(r.front_from_back, s.front_from_back) * kDeg * 1e3;
  };
  InitialTransformOptions without;
  without.use_poles = false;
  const InitialTransformResult r0 =
      EstimateInitialTransform(s.front, s.back, without);
  ASSERT_TRUE(r0.ok()) << r0.message;
  // Trunks biased by 2 x 15 mrad relative, grounds exact, equal weights.
  EXPECT_GT(tilt_mrad(r0), 10.0);
  EXPECT_EQ(r0.report.num_pole_pairs, 0u);
  const InitialTransformResult r1 = EstimateInitialTransform(s.front, s.back);
  ASSERT_TRUE(r1.ok()) << r1.message;
  EXPECT_EQ(r1.report.num_pole_pairs, 2u);
  EXPECT_EQ(r1.report.num_pole_pairs_used, 2u);
  // Weighted least squares: 6 trunk pairs at 30 mrad with weight 1 against
  // 6 exact grounds (1) and 2 exact poles (10^2 each): 30 * 6 / 212.
  EXPECT_LT(tilt_mrad(r1), 1.5);
  std::vector<std::string> pole_ids;
  for (const auto& res : r1.residuals) {
    if (res.kind == "pole") pole_ids.push_back(res.tree_id);
  }
  EXPECT_EQ(pole_ids, (std::vector<std::string>{"P-01~P-02", "P-02~P-01"}));
  EXPECT_NE(InitialTransformToJson(r1).find("\"num_pole_pairs_used\": 2"),
            std::string::npos);
  // A pole that only one side has, or one the other side has elsewhere, is
  // not matched.
  Scene one = s;
  one.front.poles.pop_back();
  one.front.poles[0].cylinder.point +=
      0.8 * (s.front_from_back.RotationMatrix() * row_b);
  const InitialTransformResult r2 =
      EstimateInitialTransform(one.front, one.back);
  ASSERT_TRUE(r2.ok());
  EXPECT_EQ(r2.report.num_pole_pairs, 0u);
  EXPECT_NEAR(tilt_mrad(r2), tilt_mrad(r0), 1e-6);
}

TEST(InitialTransform, TrellisPlaneSetsTheRollThatBiasedTrunkAxesMiss) {
  SceneSpec spec;
  spec.num_trees = 6;
  spec.vertical = true;
  spec.seed = 23;
  Scene s = MakeScene(spec);
  // Trunk axes turned about the row towards each side's camera (15 mrad,
  // opposite on the two sides), with scatter so that their noise estimate
  // is not zero.
  std::mt19937_64 rng(5);
  for (SideSemantics* sem : {&s.front, &s.back}) {
    const Eigen::Vector3d row =
        (sem->trunks.back().cylinder.point - sem->trunks.front().cylinder.point)
            .normalized();
    const double sign = sem == &s.front ? 1.0 : -1.0;
    for (auto& t : sem->trunks) {
      t.cylinder.axis =
          Perturb(Eigen::AngleAxisd(sign * 0.015, row) * t.cylinder.axis,
                  0.3 * kDeg, rng);
    }
  }
  // The wires' vertical plane through the trunk line, exact on both sides
  // (each side's normal sign its own), its tilt sigma 0.5 mrad per side.
  const Eigen::Vector3d up_b = s.back.grounds[0].plane.normal;
  const Eigen::Vector3d row_b = (s.back.trunks.back().cylinder.point -
                                 s.back.trunks.front().cylinder.point)
                                    .normalized();
  TrellisPlaneObject pb;
  pb.plane.point = s.back.trunks[2].cylinder.point + 1.0 * up_b;
  pb.plane.normal = up_b.cross(row_b).normalized();
  pb.tilt_sigma_rad = pb.yaw_sigma_rad = 5e-4;
  TrellisPlaneObject pf = pb;
  pf.plane.point = s.front_from_back * pb.plane.point +
                   0.5 * (s.front_from_back.RotationMatrix() * row_b);
  pf.plane.normal = -(s.front_from_back.RotationMatrix() * pb.plane.normal);
  s.back.trellis_plane = pb;
  s.front.trellis_plane = pf;
  const auto tilt_mrad = [&](const InitialTransformResult& r) {
    return RotationErrorDeg(r.front_from_back, s.front_from_back) * kDeg * 1e3;
  };
  InitialTransformOptions o;
  o.use_poles = false;
  const InitialTransformResult r0 =
      EstimateInitialTransform(s.front, s.back, o);
  ASSERT_TRUE(r0.ok()) << r0.message;
  EXPECT_EQ(r0.report.trellis_plane, "off");
  EXPECT_GT(tilt_mrad(r0), 10.0);
  o.use_trellis_plane = true;
  const InitialTransformResult r1 =
      EstimateInitialTransform(s.front, s.back, o);
  ASSERT_TRUE(r1.ok()) << r1.message;
  EXPECT_EQ(r1.report.trellis_plane, "used");
  EXPECT_GT(r1.report.trellis_weight, 1.0);
  EXPECT_NEAR(r1.report.trellis_sigma_rad, std::sqrt(2.0) * 5e-4, 1e-12);
  // The roll is set; what is left is the trunks' pull on the pitch about
  // the across axis, which the plane does not observe (at most a few
  // tenths of a mrad here).
  EXPECT_LT(tilt_mrad(r1), 1.0);
  EXPECT_GT(std::abs(r1.report.trellis_roll_change_mrad), 10.0);
  EXPECT_NE(InitialTransformToJson(r1).find("\"trellis_plane\": \"used\""),
            std::string::npos);
  // Only one side with a plane: not used, and said so.
  Scene one = s;
  one.back.trellis_plane.reset();
  const InitialTransformResult r2 =
      EstimateInitialTransform(one.front, one.back, o);
  ASSERT_TRUE(r2.ok());
  EXPECT_EQ(r2.report.trellis_plane, "not_found_back");
  EXPECT_NEAR(tilt_mrad(r2), tilt_mrad(r0), 1e-6);
  // A plane that disagrees with the rest by far more than its sigma (a
  // wrong plane, e.g. a neighbouring row's wires turned by 0.2 rad) is
  // rejected.
  Scene wrong = s;
  wrong.back.trellis_plane->plane.normal =
      Eigen::AngleAxisd(0.2, row_b) * pb.plane.normal;
  const InitialTransformResult r3 =
      EstimateInitialTransform(wrong.front, wrong.back, o);
  ASSERT_TRUE(r3.ok());
  EXPECT_EQ(r3.report.trellis_plane, "rejected");
  EXPECT_NEAR(tilt_mrad(r3), tilt_mrad(r0), 1e-6);
}

TEST(InitialTransform, OptionsCheckNamesTheField) {
  InitialTransformOptions o;
  o.inlier_distance_m = 0;
  test::ExpectInvalidArgumentNaming([&] { o.Check(); }, "inlier_distance_m");
  InitialTransformOptions h;
  h.max_hypotheses = 0;
  EXPECT_THROW(h.Check(), std::invalid_argument);
  InitialTransformOptions pw;
  pw.pole_axis_weight = 0;
  test::ExpectInvalidArgumentNaming([&] { pw.Check(); }, "pole_axis_weight");
  InitialTransformOptions w;
  w.trunk_axis_weight = -1;
  EXPECT_THROW(EstimateInitialTransform({}, {}, w), std::invalid_argument);
}

TEST(InitialTransform, JsonRoundTripAndBadFiles) {
  const Scene s = MakeScene({});
  const auto r = EstimateInitialTransform(s.front, s.back);
  ASSERT_TRUE(r.ok());
  test::TempDir dir;
  const std::string path = dir / "initial.json";
  std::ofstream(path) << InitialTransformToJson(r);
  const InitialTransformFile f = ReadInitialTransform(path);
  EXPECT_LT(RotationErrorDeg(f.front_from_back, r.front_from_back), 1e-9);
  EXPECT_LT(
      (f.front_from_back.translation - r.front_from_back.translation).norm(),
      1e-9);

  auto expect_bad = [&](const std::string& text, const std::string& what) {
    const std::string bad = dir / "bad.json";
    std::ofstream(bad) << text;
    SCOPED_TRACE(text);
    test::ExpectInputError([&] { ReadInitialTransform(bad); }, {bad, what});
  };
  expect_bad("{", "malformed JSON");
  expect_bad("{\"status\": \"degenerate\", \"message\": \"x\"}", "degenerate");
  expect_bad("{\"status\": \"ok\"}", "front_from_back");
  expect_bad(
      "{\"front_from_back\": {\"rotation\": [[2,0,0],[0,1,0],[0,0,1]], "
      "\"translation\": [0,0,0]}}",
      "not a rotation");
  expect_bad(
      "{\"front_from_back\": {\"rotation\": [[1,0,0],[0,1,0],[0,0,1]], "
      "\"translation\": [0,0]}}",
      "translation");
  EXPECT_THROW(ReadInitialTransform(dir / "missing.json"), InputError);
}

}  // namespace
}  // namespace treemorph
