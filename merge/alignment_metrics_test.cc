#include "merge/alignment_metrics.h"

#include <gtest/gtest.h>

#include "merge/drift.h"
#include "merge/semantic_transform.h"
#include "merge/synthetic_two_sided.h"

namespace treemorph {
namespace {

TEST(AlignmentMetrics, DistanceOfParallelAndTiltedAxesAtTheMeasurementHeight) {
  Plane ground;  // z = 0, normal up
  Cylinder f, b;
  f.point = Eigen::Vector3d(0, 0, 0.5);
  f.axis = Eigen::Vector3d::UnitZ();
  b = f;
  b.point = Eigen::Vector3d(0.004, 0.003, 1.0);  // parallel, 5 mm apart
  TrunkAlignment a = ComputeTrunkAlignment("T", f, &ground, b, &ground, 0.3);
  EXPECT_NEAR(a.distance_m, 0.005, 1e-12);
  EXPECT_NEAR(a.axis_angle_deg, 0.0, 1e-9);
  EXPECT_NEAR(a.ground_offset_m, 0.0, 1e-12);
  // Axis sign does not matter.
  b.axis = -b.axis;
  EXPECT_NEAR(
      ComputeTrunkAlignment("T", f, &ground, b, &ground, 0.3).distance_m, 0.005,
      1e-12);

  // Back axis crossing the front axis at height 0.3 with a 10 degree tilt:
  // zero at 0.3, and 0.1 * tan(10 deg) when measured at 0.4.
  const double tilt = 10.0 * M_PI / 180.0;
  b.axis = Eigen::Vector3d(std::sin(tilt), 0, std::cos(tilt));
  b.point = Eigen::Vector3d(0, 0, 0.3);
  a = ComputeTrunkAlignment("T", f, &ground, b, &ground, 0.3);
  // M_F = (0,0,0.3) lies on the back axis; M_B is 0.3 along the tilted axis
  // from its base (-0.3 tan, 0, 0), i.e. slightly lower and to the side.
  EXPECT_NEAR(a.front_to_back_m, 0.0, 1e-12);
  EXPECT_NEAR(a.back_to_front_m,
              std::abs(-0.3 * std::tan(tilt) + 0.3 * std::sin(tilt)), 1e-12);
  EXPECT_LT(a.distance_m, 0.001);
  EXPECT_NEAR(a.axis_angle_deg, 10.0, 1e-9);
  a = ComputeTrunkAlignment("T", f, &ground, b, &ground, 0.4);
  // M_F = (0,0,0.4): distance to the tilted line = 0.1 sin(10deg);
  // M_B = 0.4/cos along the back axis from the base (0, 0, 0) ... the base
  // of the back axis is (-0.3 tan, 0, 0); M_B is 0.4 along the axis from it.
  const Eigen::Vector3d base_b(-0.3 * std::tan(tilt), 0, 0);
  const Eigen::Vector3d mb = base_b + 0.4 * b.axis;
  const double expected =
      0.5 * (0.1 * std::sin(tilt) + std::hypot(mb.x(), mb.y()));
  EXPECT_NEAR(a.distance_m, expected, 1e-12);

  // Without grounds the cylinder points are used.
  const Cylinder g = f;
  Cylinder h = f;
  h.point.x() += 0.01;
  EXPECT_NEAR(
      ComputeTrunkAlignment("T", g, nullptr, h, nullptr, 0.3).distance_m, 0.01,
      1e-12);
}

TEST(AlignmentMetrics, RowAlignmentPairsByTreeIdAndSummarizes) {
  SideSemantics f, b;
  for (int i = 0; i < 3; ++i) {
    TrunkObject t;
    t.tree_id = "T-" + std::to_string(i);
    t.cylinder.point = Eigen::Vector3d(i, 0, 0.3);
    t.cylinder.radius = 0.03;
    f.trunks.push_back(t);
    t.cylinder.point.y() += 0.001 * (i + 1);
    b.trunks.push_back(t);
  }
  b.trunks[2].status = "fit_failed";
  const auto a = ComputeRowAlignment(f, b);
  ASSERT_EQ(a.size(), 2u);
  const AlignmentSummary s = Summarize(a);
  EXPECT_NEAR(s.mean_m, 0.0015, 1e-12);
  EXPECT_NEAR(s.max_m, 0.002, 1e-12);
}

TEST(Drift, ZeroDriftIsTheIdentityAndDriftIsSmoothAndSeeded) {
  SyntheticTwoSidedOptions so;
  so.num_trees = 4;
  so.feature_points_per_tree = 15;
  so.semantic_points_per_frame = 5;
  const SyntheticTwoSidedScene scene = MakeSyntheticTwoSidedScene(so);

  DriftOptions none;
  none.yaw_deg_per_10m = 0;
  none.walk_sigma_m_per_sqrt_m = 0;
  Reconstruction r0 = scene.back;
  SideSemantics s0 = scene.back_semantics;
  InjectDrift(none, &r0, &s0);
  for (size_t i = 0; i < r0.points3D.size(); ++i) {
    EXPECT_LT((r0.points3D[i].xyz - scene.back.points3D[i].xyz).norm(), 1e-12);
  }

  DriftOptions d;
  d.yaw_deg_per_10m = 2.0;
  d.walk_sigma_m_per_sqrt_m = 0.0;
  d.up = scene.back_from_world.RotationMatrix() * Eigen::Vector3d::UnitZ();
  Reconstruction r1 = scene.back;
  SideSemantics s1 = scene.back_semantics;
  const DriftReport rep = InjectDrift(d, &r1, &s1);
  EXPECT_NEAR(rep.final_yaw_deg, 2.0 * rep.path_length_m / 10.0, 1e-9);
  EXPECT_GT(rep.max_camera_displacement_m, 0.005);
  // Yaw only: camera heights along up do not change.
  for (size_t i = 0; i < r1.images.size(); ++i) {
    const double h0 =
        d.up->dot(scene.back.ProjectionCenter(scene.back.images[i].image_id));
    const double h1 = d.up->dot(r1.ProjectionCenter(r1.images[i].image_id));
    EXPECT_NEAR(h0, h1, 1e-9);
  }
  // A point keeps its exact camera coordinates in the frame that moved it
  // (its first observer), so the model stays locally consistent.
  for (const auto& p1 : r1.points3D) {
    const ModelPoint3D* p0 = scene.back.FindPoint3D(p1.point3D_id);
    image_t first = p1.track[0].image_id;
    for (const auto& el : p1.track) {
      if (scene.back.FindImage(el.image_id)->name <
          scene.back.FindImage(first)->name) {
        first = el.image_id;
      }
    }
    const Eigen::Vector3d x0 =
        scene.back.FindImage(first)->cam_from_world * p0->xyz;
    const Eigen::Vector3d x1 = r1.FindImage(first)->cam_from_world * p1.xyz;
    EXPECT_LT((x0 - x1).norm(), 1e-9);
  }
  // The fitted objects moved with their frames: the trunk stays where its
  // observations put it (first observing frame, camera coordinates).
  for (size_t t = 0; t < s1.trunks.size(); ++t) {
    const std::string& name = s1.trunks[t].observations[0].image_name;
    const Eigen::Vector3d p_cam0 =
        scene.back.FindImageByName(name)->cam_from_world *
        scene.back_semantics.trunks[t].cylinder.point;
    const Eigen::Vector3d p_cam1 =
        r1.FindImageByName(name)->cam_from_world * s1.trunks[t].cylinder.point;
    // Mean correction of the frames vs this frame's: within the drift
    // change across the observing frames (1 m of path at 2 deg / 10 m:
    // 0.1 deg about a pivot ~1.6 m away, < 4 mm).
    EXPECT_LT((p_cam0 - p_cam1).norm(), 4e-3);
  }
  // ... and the last tree, metres down the trajectory, really moved.
  EXPECT_GT((s1.trunks.back().cylinder.point -
             scene.back_semantics.trunks.back().cylinder.point)
                .norm(),
            0.002);
  // Same seed, same drift; another seed, another walk.
  DriftOptions w = d;
  w.walk_sigma_m_per_sqrt_m = 0.003;
  Reconstruction a = scene.back, b = scene.back, c = scene.back;
  InjectDrift(w, &a, nullptr);
  InjectDrift(w, &b, nullptr);
  w.seed = 2;
  InjectDrift(w, &c, nullptr);
  EXPECT_EQ((a.points3D.back().xyz - b.points3D.back().xyz).norm(), 0.0);
  EXPECT_GT((a.points3D.back().xyz - c.points3D.back().xyz).norm(), 1e-6);

  DriftOptions bad;
  bad.walk_sigma_m_per_sqrt_m = -1;
  EXPECT_THROW(bad.Check(), std::invalid_argument);
}

TEST(SemanticTransform, ReconstructionAndSemanticsFollowARigidChange) {
  SyntheticTwoSidedOptions so;
  so.num_trees = 3;
  so.feature_points_per_tree = 9;
  so.semantic_points_per_frame = 3;
  const SyntheticTwoSidedScene scene = MakeSyntheticTwoSidedScene(so);
  Reconstruction back = scene.back;
  SideSemantics sem = scene.back_semantics;
  TransformReconstruction(scene.front_from_back_true(), &back);
  TransformSideSemantics(scene.front_from_back_true(), &sem);
  // Now in the world frame: equal to the truth.
  for (size_t t = 0; t < sem.trunks.size(); ++t) {
    const SyntheticTree& tree = scene.trees[t];
    EXPECT_LT(
        (sem.trunks[t].cylinder.point - (tree.base + 0.3 * tree.axis)).norm(),
        1e-9);
    EXPECT_LT((sem.trunks[t].cylinder.axis - tree.axis).norm(), 1e-9);
  }
  // Camera-frame coordinates of every point are unchanged.
  for (const auto& p : back.points3D) {
    const auto& el = p.track[0];
    const Eigen::Vector3d a =
        back.FindImage(el.image_id)->cam_from_world * p.xyz;
    const Eigen::Vector3d b =
        scene.back.FindImage(el.image_id)->cam_from_world *
        scene.back.FindPoint3D(p.point3D_id)->xyz;
    EXPECT_LT((a - b).norm(), 1e-9);
  }
}

}  // namespace
}  // namespace treemorph
