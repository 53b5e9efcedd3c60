#include "semantic/side_extraction.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "colmap_ext/row_dataset.h"
#include "tests/synthetic_depth.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

using test::AnalyticScene;

constexpr double kDeg = M_PI / 180.0;

// An analytic side: five cameras (320 x 240, f = 307.5 px) at x = -0.15 ..
// 0.15 m looking along world +z (x right, y down, so "up" is -y); a trunk
// (vertical cylinder, axis x = 0, z = 1.3 m, r = 4 cm), the ground plane
// y = 0.4 m below the cameras (normal -y) and a wall at z = 2 m (normal -z).
// Depth: exact ray-cast plus N(0, 1 mm); rows 0-29 have no depth (sky).
// Colour: 4 x 4 supersampled labels (trunk dark, ground and wall bright).
// Trunk polygons (T-01) in frames 1-3 around the band y in [0.02, 0.18] m
// (centre 0.3 m above the ground), 4 px outside each silhouette; a ground
// rectangle (T-01) in frame 2 over rows 185-239.
struct AnalyticSide {
  AnalyticScene scene;
  CameraIntrinsics camera = test::TestCamera(320, 240);
  std::vector<Rigid3d> poses;
  std::vector<cv::Mat> depth, color;
  Cylinder trunk;
  Plane ground;
  SideExtractionInput input;

  // with_pole: a second trunk T-02 at x = -0.5 m (polygons in frames 0-2)
  // and a trellis pole (plumb, r = 5 cm) at x = 0.35, z = 1.5 m.
  Cylinder trunk2, pole;
  explicit AnalyticSide(bool with_pole = false) {
    trunk.point = Eigen::Vector3d(0, 0, 1.3);
    trunk.axis = Eigen::Vector3d(0, -1, 0);
    trunk.radius = 0.04;
    ground.point = Eigen::Vector3d(0, 0.4, 1.3);
    ground.normal = Eigen::Vector3d(0, -1, 0);
    scene.planes.push_back({ground.point, ground.normal});
    scene.planes.push_back(
        {Eigen::Vector3d(0, 0, 2.0), Eigen::Vector3d(0, 0, -1)});
    scene.cylinders.push_back({trunk.point, trunk.axis, trunk.radius});
    trunk2 = trunk;
    trunk2.point.x() = -0.5;
    pole.point = Eigen::Vector3d(0.35, 0, 1.5);
    pole.axis = trunk.axis;
    pole.radius = 0.05;
    if (with_pole) {
      scene.cylinders.push_back({trunk2.point, trunk2.axis, trunk2.radius});
      scene.cylinders.push_back({pole.point, pole.axis, pole.radius});
    }
    const int trunk_id = 2;  // the first cylinder; all cylinders are dark
    std::mt19937 rng(5);
    for (int k = 0; k < 5; ++k) {
      const Rigid3d pose =
          test::CameraAt(Eigen::Vector3d(-0.15 + 0.075 * k, 0, 0));
      poses.push_back(pose);
      cv::Mat d;
      scene.Render(camera, pose, &d);
      test::AddDepthNoise(0.001, &rng, &d);
      d.rowRange(0, 30).setTo(0);
      depth.push_back(d);
      cv::Mat c(camera.height, camera.width, CV_8UC3);
      const Eigen::Matrix3d R = pose.RotationMatrix();
      for (int v = 0; v < camera.height; ++v) {
        for (int u = 0; u < camera.width; ++u) {
          double sum = 0;
          for (int sv = 0; sv < 4; ++sv) {
            for (int su = 0; su < 4; ++su) {
              const Eigen::Vector2d px(u - 0.375 + 0.25 * su,
                                       v - 0.375 + 0.25 * sv);
              const Eigen::Vector2d xy = camera.CameraFromImage(px);
              double s = 0;
              int id = -1;
              const bool hit = scene.Intersect(
                  pose.translation, R * Eigen::Vector3d(xy.x(), xy.y(), 1), &s,
                  &id);
              sum += !hit             ? 200.0
                     : id >= trunk_id ? 60.0
                     : id == 0        ? 170.0
                                      : 200.0;
            }
          }
          const uint8_t g = static_cast<uint8_t>(std::lround(sum / 16));
          c.at<cv::Vec3b>(v, u) = cv::Vec3b(g, g, g);
        }
      }
      color.push_back(c);
    }
    input.side = "front";
    input.camera = camera;
    for (int k = 0; k < 5; ++k) {
      SideFrame f;
      char stem[16];
      std::snprintf(stem, sizeof(stem), "%06d", k);
      f.stem = stem;
      f.image_name = f.stem + ".png";
      f.world_from_camera = poses[k];
      input.frames.push_back(f);
    }
    for (int k = 1; k <= 3; ++k) {
      AddShape(k, TrunkPolygon(k, "T-01"));
    }
    if (with_pole) {
      for (int k = 0; k <= 2; ++k) AddShape(k, TrunkPolygon(k, "T-02", trunk2));
    }
    LabelMeShape g;
    g.label = "ground:T-01";
    g.kind = AnnotationKind::kGround;
    g.tree_id = "T-01";
    g.shape_type = "rectangle";
    g.points = {Eigen::Vector2d(0, 185), Eigen::Vector2d(319, 239)};
    AddShape(2, g);
    input.load_depth = [this](size_t i) { return depth.at(i).clone(); };
    input.load_color = [this](size_t i) { return color.at(i).clone(); };
  }

  LabelMeShape TrunkPolygon(int k, const std::string& id) const {
    return TrunkPolygon(k, id, trunk);
  }
  LabelMeShape TrunkPolygon(int k, const std::string& id,
                            const Cylinder& trunk) const {
    const double cam_x = poses[k].translation.x();
    const double f = camera.FocalX();
    const double d = trunk.point.z();
    const double u_axis =
        camera.PrincipalX() + f * (trunk.point.x() - cam_x) / d;
    const double w =
        f * trunk.radius / std::sqrt(d * d - trunk.radius * trunk.radius) + 4;
    const double z_front = d - trunk.radius;
    const double v0 = camera.PrincipalY() + f * 0.02 / z_front;
    const double v1 = camera.PrincipalY() + f * 0.18 / z_front;
    LabelMeShape s;
    s.label = "trunk:" + id;
    s.kind = AnnotationKind::kTrunk;
    s.tree_id = id;
    s.points = {
        Eigen::Vector2d(u_axis - w, v0), Eigen::Vector2d(u_axis + w, v0),
        Eigen::Vector2d(u_axis + w, v1), Eigen::Vector2d(u_axis - w, v1)};
    return s;
  }

  void AddShape(int k, const LabelMeShape& s) {
    SideFrame& f = input.frames[k];
    if (!f.annotation) {
      f.annotation = LabelMeFile();
      f.annotation->image_width = camera.width;
      f.annotation->image_height = camera.height;
    }
    f.annotation->shapes.push_back(s);
  }
};

SideExtractionOptions TestOptions() {
  SideExtractionOptions o;
  // Depth noise of the scene: 1 mm everywhere (the floor of the model).
  o.trunk.depth_sigma_at_1m_m = 0.0005;
  o.trunk.min_depth_sigma_m = 0.001;
  return o;
}

const TreeExtraction* FindTree(const SideExtractionResult& r,
                               const std::string& id) {
  for (const auto& t : r.trees) {
    if (t.tree_id == id) return &t;
  }
  return nullptr;
}

// Tolerances (derivation): the silhouette is 4 x 4 supersampled, so each
// boundary line is located to better than 0.25 px per row and, fitted over
// the ~40 band rows, to ~0.1 px; the diameter error from the lines is then
// < 2 x 0.25 px x D / f = 2 x 0.25 x 1.3 / 307.5 = 2.1 mm even with a
// quarter-pixel bias on both sides. The axis: a 0.25 px offset between the
// line ends over 40 rows tilts a line by 0.36 deg; with the depth term the
// axis is within 1 deg. Ground: ~10^4 points with 1 mm noise on a plane
// 0.4 m below; the normal's standard error is < 0.01 deg, the inlier
// threshold (3 mm) bounds any bias to atan(3 mm / 0.5 m) = 0.35 deg: 0.5 deg.
TEST(SideExtraction, AnalyticSideMatchesTheTruth) {
  const AnalyticSide side;
  const SideExtractionResult r =
      ExtractSideSemantics(side.input, TestOptions());
  ASSERT_EQ(r.trees.size(), 1u);
  const TreeExtraction& t = r.trees[0];
  EXPECT_EQ(t.trunk_status, "ok");
  ASSERT_EQ(t.frames.size(), 3u);
  EXPECT_EQ(t.frames_used, 3);
  // Frames 1 and 3 have one neighbour with a polygon, frame 2 two.
  EXPECT_EQ(t.frames[0].num_neighbor_masks, 1);
  EXPECT_EQ(t.frames[1].num_neighbor_masks, 2);
  EXPECT_EQ(r.missing_neighbor_masks, 2);
  EXPECT_NEAR(2 * t.cylinder.radius, 0.08, 0.0021);
  EXPECT_LT(std::acos(t.cylinder.axis.dot(side.trunk.axis)) / kDeg, 1.0);
  EXPECT_EQ(t.ground_status, "ok");
  EXPECT_EQ(t.ground_prior, "tree_axis");
  EXPECT_LT(std::acos(t.ground.plane.normal.dot(side.ground.normal)) / kDeg,
            0.5);
  EXPECT_NEAR(side.ground.SignedDistance(t.ground.plane.point), 0.0, 0.003);
  // The trunk point: 0.3 m above the ground on the axis, i.e. (0, 0.1, 1.3);
  // the axis position (x, z) is known to ~1 mm, the height to the ground's.
  ASSERT_TRUE(t.measurement_height_m);
  EXPECT_DOUBLE_EQ(*t.measurement_height_m, 0.3);
  EXPECT_LT((t.cylinder.point - Eigen::Vector3d(0, 0.1, 1.3)).norm(), 0.005);

  // The semantic objects: one trunk and one ground, observations on them.
  const SideSemantics& s = r.semantics;
  EXPECT_EQ(s.side, "front");
  ASSERT_EQ(s.trunks.size(), 1u);
  ASSERT_EQ(s.grounds.size(), 1u);
  EXPECT_EQ(s.trunks[0].frame_fits.size(), 3u);
  ASSERT_EQ(s.trunks[0].observations.size(), 3u);
  for (const ObjectObservation& o : s.trunks[0].observations) {
    EXPECT_FALSE(o.points_in_camera.empty());
    EXPECT_LE(o.points_in_camera.size(), 200u);
    const int k = std::stoi(o.image_name.substr(0, 6));
    for (const auto& x : o.points_in_camera) {
      // 3 sigma inlier threshold of the frame fit (1 mm noise).
      EXPECT_LT(std::abs(side.trunk.SignedDistance(side.poses[k] * x)), 0.005);
    }
  }
  ASSERT_EQ(s.grounds[0].observations.size(), 1u);
  EXPECT_EQ(s.grounds[0].observations[0].image_name, "000002.png");
  for (const auto& x : s.grounds[0].observations[0].points_in_camera) {
    EXPECT_LT(std::abs(side.ground.SignedDistance(side.poses[2] * x)), 0.005);
  }
  EXPECT_GT(s.grounds[0].t_s, 0.0);
  // The file format takes it.
  const SideSemantics back =
      ParseSideSemantics(SideSemanticsToJson(s), "semantics.json");
  EXPECT_EQ(back.trunks.size(), 1u);
  EXPECT_NE(SideExtractionReportJson(r, TestOptions()).find("\"T-01\""),
            std::string::npos);
}

// "Only the frame number is recorded": with the whole frame, the wall holds
// most points. Plain RANSAC takes the wall (normal 90 deg off); the trunk
// axis prior and the boundary condition give the ground.
TEST(SideExtraction, ModifiedRansacFindsTheGroundWherePlainTakesTheWall) {
  const AnalyticSide side;
  SideExtractionOptions o = TestOptions();
  o.ground_region = GroundRegion::kFrame;
  const SideExtractionResult modified = ExtractSideSemantics(side.input, o);
  ASSERT_EQ(modified.trees[0].ground_status, "ok");
  EXPECT_LT(
      std::acos(modified.trees[0].ground.plane.normal.dot(side.ground.normal)) /
          kDeg,
      0.5);
  o.use_ground_prior = false;
  const SideExtractionResult plain = ExtractSideSemantics(side.input, o);
  ASSERT_EQ(plain.trees[0].ground_status, "ok");
  EXPECT_EQ(plain.trees[0].ground_prior, "camera_up");
  EXPECT_GT(std::acos(std::abs(
                plain.trees[0].ground.plane.normal.dot(side.ground.normal))) /
                kDeg,
            80.0);
}

TEST(SideExtraction, UnregisteredAndFailingFramesDoNotStopTheSide) {
  AnalyticSide side;
  side.input.frames[3].world_from_camera.reset();
  side.input.frames[3].image_name.clear();
  // A second tree whose polygon lies where there is no depth (sky).
  LabelMeShape sky = side.TrunkPolygon(2, "T-02");
  for (auto& p : sky.points) p.y() = p.y() < 140 ? 5 : 25;
  side.AddShape(2, sky);
  const SideExtractionResult r =
      ExtractSideSemantics(side.input, TestOptions());
  ASSERT_EQ(r.trees.size(), 2u);
  const TreeExtraction* t1 = FindTree(r, "T-01");
  const TreeExtraction* t2 = FindTree(r, "T-02");
  ASSERT_TRUE(t1 && t2);
  EXPECT_EQ(t1->trunk_status, "ok");
  EXPECT_EQ(t1->frames_used, 2);
  EXPECT_EQ(t1->frames[2].status, "unregistered");
  EXPECT_EQ(t1->frames[1].num_neighbor_masks, 1);  // frame 3 unregistered
  EXPECT_NEAR(2 * t1->cylinder.radius, 0.08, 0.0021);
  EXPECT_EQ(t2->trunk_status, "no_frame_fit");
  EXPECT_EQ(t2->frames[0].status, "too_few_points");
  EXPECT_EQ(t2->ground_status, "no_ground_annotation");
  EXPECT_EQ(r.skipped.at("unregistered"), 1);
  EXPECT_EQ(r.skipped.at("too_few_points"), 1);
  EXPECT_EQ(r.num_registered, 4);
  // T-02 has no cylinder: it is left out of the semantics file.
  ASSERT_EQ(r.semantics.trunks.size(), 1u);
  EXPECT_EQ(r.semantics.trunks[0].tree_id, "T-01");
}

// Step 7: the pole is found in the frames' depth along the line of the two
// trunks. The 240-row frames see it over about 1 m (the ground 0.4 m below
// the cameras to the image top), so the minimum length is lowered. Known
// answer: the pole of the scene; 1 mm depth noise over ~1 m of a 5 cm pole
// fixes the axis to well under half a degree.
TEST(SideExtraction, TrellisPoleAlongTheTrunkLine) {
  const AnalyticSide side(true);
  SideExtractionOptions o = TestOptions();
  o.poles.min_length_m = 0.6;
  const SideExtractionResult r = ExtractSideSemantics(side.input, o);
  ASSERT_EQ(r.semantics.trunks.size(), 2u) << r.semantics.trunks.size();
  ASSERT_EQ(r.semantics.poles.size(), 1u) << r.poles.num_candidates;
  const PoleObject& p = r.semantics.poles[0];
  EXPECT_EQ(p.id, "P-01");
  EXPECT_LT(std::acos(std::min(1.0, p.cylinder.axis.dot(side.pole.axis))) / kDeg,
            0.5);
  EXPECT_NEAR(p.cylinder.radius, 0.05, 0.003);
  EXPECT_LT(std::abs(side.pole.SignedDistance(p.cylinder.point) + 0.05), 0.003);
  EXPECT_GT(p.height_max - p.height_min, 0.6);
  EXPECT_NE(SideExtractionReportJson(r, o).find("\"P-01\""), std::string::npos);
  // Off: no poles, the rest unchanged.
  o.detect_poles = false;
  const SideExtractionResult off = ExtractSideSemantics(side.input, o);
  EXPECT_TRUE(off.semantics.poles.empty());
  ASSERT_EQ(off.semantics.trunks.size(), 2u);
  EXPECT_EQ(off.semantics.trunks[0].cylinder.radius,
            r.semantics.trunks[0].cylinder.radius);
}

TEST(SideExtraction, GroundWithoutOwnTrunkUsesTheSideAxis) {
  AnalyticSide side;
  LabelMeShape g = side.input.frames[2].annotation->shapes.back();
  g.label = "ground:T-03";
  g.tree_id = "T-03";
  side.AddShape(1, g);
  const SideExtractionResult r =
      ExtractSideSemantics(side.input, TestOptions());
  const TreeExtraction* t3 = FindTree(r, "T-03");
  ASSERT_TRUE(t3);
  EXPECT_EQ(t3->trunk_status, "no_trunk_annotation");
  EXPECT_EQ(t3->ground_prior, "side_mean_axis");
  EXPECT_EQ(t3->ground_status, "ok");
  EXPECT_LT(std::acos(t3->ground.plane.normal.dot(side.ground.normal)) / kDeg,
            0.5);
}

TEST(SideExtraction, BadOptionsAndInputAreRejected) {
  const AnalyticSide side;
  SideExtractionOptions o = TestOptions();
  o.max_observation_points = 0;
  test::ExpectInvalidArgumentNaming(
      [&] { ExtractSideSemantics(side.input, o); }, "max_observation_points");
  SideExtractionInput in = side.input;
  in.side = "left";
  EXPECT_THROW(ExtractSideSemantics(in, TestOptions()), std::invalid_argument);
  // A loader error (missing file) propagates.
  in = side.input;
  in.load_depth = [](size_t) -> cv::Mat {
    throw std::runtime_error("depth/000001.png: missing");
  };
  EXPECT_THROW(ExtractSideSemantics(in, TestOptions()), std::runtime_error);
}

TEST(SideExtraction, ThreadsGiveTheSameResult) {
  const AnalyticSide side;
  SideExtractionOptions o = TestOptions();
  const SideExtractionResult a = ExtractSideSemantics(side.input, o);
  o.num_threads = 3;
  const SideExtractionResult b = ExtractSideSemantics(side.input, o);
  EXPECT_EQ(SideSemanticsToJson(a.semantics), SideSemanticsToJson(b.semantics));
}

}  // namespace
}  // namespace treemorph
