#include "semantic/semantic_objects.h"

#include <gtest/gtest.h>

#include "colmap_ext/error.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

SideSemantics Example() {
  SideSemantics s;
  s.side = "back";
  TrunkObject t;
  t.tree_id = "T-03";
  t.cylinder.point = Eigen::Vector3d(1.25, -0.01, 0.3);
  t.cylinder.axis = Eigen::Vector3d(0.01, 0.02, 1).normalized();
  t.cylinder.radius = 0.031234567890123;
  t.measurement_height_m = 0.3;
  TrunkFrameFit f;
  f.image_name = "000012.png";
  f.cylinder = t.cylinder;
  f.height_min = -0.05;
  f.height_max = 0.07;
  f.num_inliers = 812;
  f.rms_point_m = 0.0021;
  t.frame_fits.push_back(f);
  t.observations.push_back({"000012.png", {Eigen::Vector3d(0.1, 0.2, 1.1),
                                           Eigen::Vector3d(0.11, 0.2, 1.09)}});
  s.trunks.push_back(t);
  GroundObject g;
  g.tree_id = "T-03";
  g.plane.point = Eigen::Vector3d(1.2, 0, -0.02);
  g.plane.normal = Eigen::Vector3d(0.05, 0, 1).normalized();
  g.t_s = 0.025;
  g.observations.push_back({"000013.png", {Eigen::Vector3d(0, 0.5, 1.5)}});
  s.grounds.push_back(g);
  PoleObject p;
  p.id = "P-01";
  p.cylinder.point = Eigen::Vector3d(1.7, 0.02, 1.4);
  p.cylinder.axis = Eigen::Vector3d(-0.03, 0.01, 1).normalized();
  p.cylinder.radius = 0.0512345678901;
  p.height_min = -1.2;
  p.height_max = 1.75;
  p.num_inliers = 9000;
  p.rms_m = 0.004;
  p.coverage = 0.9;
  s.poles.push_back(p);
  TrellisPlaneObject tp;
  tp.plane.point = Eigen::Vector3d(3.1, 0.02, 1.5);
  tp.plane.normal = Eigen::Vector3d(0.01, 1, -0.002).normalized();
  tp.tilt_sigma_rad = 0.0012345678901;
  tp.yaw_sigma_rad = 0.0001;
  tp.num_wire_points = 2500;
  tp.rms_m = 0.018;
  tp.along_span_m = 7.7;
  tp.height_span_m = 1.55;
  s.trellis_plane = tp;
  return s;
}

TEST(SemanticObjects, RoundTripIsExact) {
  test::TempDir dir;
  const SideSemantics s = Example();
  WriteSideSemantics(dir / "semantics.json", s);
  const SideSemantics r = ReadSideSemantics(dir / "semantics.json");
  ASSERT_EQ(r.trunks.size(), 1u);
  ASSERT_EQ(r.grounds.size(), 1u);
  EXPECT_EQ(r.side, "back");
  const TrunkObject& t = r.trunks[0];
  EXPECT_EQ(t.tree_id, "T-03");
  EXPECT_EQ(t.cylinder.radius, s.trunks[0].cylinder.radius);
  EXPECT_TRUE(t.cylinder.axis.isApprox(s.trunks[0].cylinder.axis, 1e-15));
  EXPECT_EQ(*t.measurement_height_m, 0.3);
  ASSERT_EQ(t.frame_fits.size(), 1u);
  EXPECT_EQ(t.frame_fits[0].num_inliers, 812u);
  ASSERT_EQ(t.observations.size(), 1u);
  EXPECT_EQ(t.observations[0].points_in_camera[1], Eigen::Vector3d(0.11, 0.2, 1.09));
  EXPECT_EQ(r.grounds[0].t_s, 0.025);
  EXPECT_NE(r.FindGround("T-03"), nullptr);
  EXPECT_EQ(r.FindTrunk("T-99"), nullptr);
  ASSERT_EQ(r.poles.size(), 1u);
  EXPECT_EQ(r.poles[0].id, "P-01");
  EXPECT_EQ(r.poles[0].cylinder.radius, s.poles[0].cylinder.radius);
  EXPECT_TRUE(r.poles[0].cylinder.axis.isApprox(s.poles[0].cylinder.axis, 1e-15));
  EXPECT_EQ(r.poles[0].height_max, 1.75);
  EXPECT_EQ(r.poles[0].num_inliers, 9000u);
  ASSERT_TRUE(r.trellis_plane.has_value());
  EXPECT_TRUE(r.trellis_plane->plane.normal.isApprox(
      s.trellis_plane->plane.normal, 1e-15));
  EXPECT_EQ(r.trellis_plane->tilt_sigma_rad, s.trellis_plane->tilt_sigma_rad);
  EXPECT_EQ(r.trellis_plane->num_wire_points, 2500);
}

TEST(SemanticObjects, ReadingAnotherSidesFileIsAnInputError) {
  test::TempDir dir;
  const std::string path = dir / "semantics.json";
  WriteSideSemantics(path, Example());  // the back side
  EXPECT_EQ(ReadSideSemantics(path, "back").trunks.size(), 1u);
  test::ExpectInputErrorAt(path, [&] { ReadSideSemantics(path, "front"); },
                           {"holds side \"back\"", "expected \"front\""});
}

TEST(SemanticObjects, FilesWithoutPolesStillRead) {
  const SideSemantics r = ParseSideSemantics(
      R"({"side":"front","trunks":[],"grounds":[]})", "/x/semantics.json");
  EXPECT_TRUE(r.poles.empty());
  EXPECT_FALSE(r.trellis_plane.has_value());
}

TEST(SemanticObjects, RejectsMalformedFiles) {
  const std::string good = SideSemanticsToJson(Example());
  auto expect_rejected = [](const std::string& text,
                            const std::string& needle) {
    test::ExpectInputError(
        [&] { ParseSideSemantics(text, "/x/semantics.json"); },
        {"/x/semantics.json", needle});
  };
  expect_rejected("{", "malformed JSON");
  expect_rejected(R"({"side":"left","trunks":[],"grounds":[]})", "side");
  expect_rejected(R"({"side":"front","grounds":[]})", "trunks");
  expect_rejected(
      R"({"side":"front","trunks":[{"tree_id":"T-1","status":"ok","cylinder":{"point":[0,0,0],"axis":[0,0,2],"radius":0.03}}],"grounds":[]})",
      "unit vector");
  expect_rejected(
      R"({"side":"front","trunks":[{"tree_id":"T-1","status":"ok","cylinder":{"point":[0,0,0],"axis":[0,0,1],"radius":-1}}],"grounds":[]})",
      "radius");
  expect_rejected(
      R"({"side":"front","trunks":[],"grounds":[{"tree_id":"T-1","status":"ok","point":[0,0],"normal":[0,0,1],"t_s":0.1}]})",
      "3 numbers");
  const std::string pole =
      R"({"id":"P-01","cylinder":{"point":[0,0,0],"axis":[0,0,1],"radius":0.05},"height_min":1,"height_max":0.5,"num_inliers":10,"rms_m":0.01,"coverage":1})";
  expect_rejected(R"({"side":"front","trunks":[],"grounds":[],"poles":[)" + pole + "]}",
                  "height_max");
  expect_rejected(R"({"side":"front","trunks":[],"grounds":[],"poles":{}})",
                  "poles must be an array");
  expect_rejected(
      R"({"side":"front","trunks":[],"grounds":[],"trellis_plane":{"point":[0,0,0],"normal":[0,1,0],"tilt_sigma_rad":0,"yaw_sigma_rad":0.001,"num_wire_points":10,"rms_m":0.01,"along_span_m":5,"height_span_m":1}})",
      "sigmas must be positive");
  expect_rejected(
      R"({"side":"front","trunks":[],"grounds":[],"trellis_plane":{"point":[0,0,0],"normal":[0,2,0],"tilt_sigma_rad":0.001,"yaw_sigma_rad":0.001,"num_wire_points":10,"rms_m":0.01,"along_span_m":5,"height_span_m":1}})",
      "unit vector");
  EXPECT_NO_THROW(ParseSideSemantics(good, "x"));
}

}  // namespace
}  // namespace treemorph

namespace treemorph {
namespace {

// Fuzzing findings (fuzz/corpus/semantics/regress_*): a negative or huge
// count (num_inliers, num_wire_points) was converted to size_t / int
// unchecked (undefined behaviour); a number overflowing a double escaped
// as nlohmann's out_of_range; now each is an InputError naming the file.
TEST(SideSemantics, FuzzRegressionInputsAreRefused) {
  const auto inputs = test::FuzzRegressionInputs("semantics");
  ASSERT_GE(inputs.size(), 2u);
  for (const std::string& path : inputs) {
    SCOPED_TRACE(path);
    test::ExpectInputErrorAt(path, [&] { ReadSideSemantics(path); }, {});
  }
}

}  // namespace
}  // namespace treemorph
