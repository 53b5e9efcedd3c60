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
}

TEST(SemanticObjects, RejectsMalformedFiles) {
  const std::string good = SideSemanticsToJson(Example());
  auto expect_rejected = [](const std::string& text, const std::string& needle) {
    try {
      ParseSideSemantics(text, "/x/semantics.json");
      ADD_FAILURE() << "accepted: " << needle;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("/x/semantics.json"), std::string::npos);
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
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
  EXPECT_NO_THROW(ParseSideSemantics(good, "x"));
}

}  // namespace
}  // namespace treemorph
