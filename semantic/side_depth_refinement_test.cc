#include "semantic/side_depth_refinement.h"

#include <gtest/gtest.h>

#include <optional>
#include <vector>

#include "tests/test_support.h"

namespace treemorph {
namespace {

// Frames 0..7: all with depth but 6; 2 and 5 annotated; 3 and 7 not
// registered.
struct Side8 {
  std::vector<Frame> frames;
  std::vector<std::optional<Rigid3d>> poses;
  Side8() {
    for (int i = 0; i < 8; ++i) {
      Frame f;
      f.stem = "00000" + std::to_string(i);
      f.color_path = "c/" + f.stem + ".png";
      if (i != 6) f.depth_path = "d/" + f.stem + ".png";
      if (i == 2 || i == 5) f.annotation_path = "a/" + f.stem + ".json";
      frames.push_back(f);
      poses.push_back(i == 3 || i == 7
                          ? std::nullopt
                          : std::optional<Rigid3d>(Rigid3d(
                                Eigen::Matrix3d::Identity(),
                                Eigen::Vector3d(0.1 * i, 0, 0))));
    }
  }
};

TEST(PlanSideDepthRefinement, AllRefinesEveryRegisteredFrameWithDepth) {
  const Side8 s;
  const SideDepthPlan p =
      PlanSideDepthRefinement(s.frames, s.poses, {}, "m", "ROW/front");
  EXPECT_EQ(p.registered, (std::vector<size_t>{0, 1, 2, 4, 5}));
  EXPECT_EQ(p.refined, (std::vector<size_t>{0, 1, 2, 3, 4}));
  EXPECT_EQ(p.floating_only, (std::vector<size_t>{3, 7}));
  EXPECT_EQ(p.num_floating_only_registered, 0u);
  ASSERT_EQ(p.poses.size(), 5u);
  EXPECT_DOUBLE_EQ(p.poses[3].translation.x(), 0.4);
}

TEST(PlanSideDepthRefinement, AnnotatedRefinesTheAnnotatedFramesAndNeighbours) {
  const Side8 s;
  SideDepthPlanOptions o;
  o.frames = "annotated";
  o.annotated_neighbors = 1;  // 1-3 and 4-6 wanted
  const SideDepthPlan p =
      PlanSideDepthRefinement(s.frames, s.poses, o, "m", "ROW/front");
  // Registered 0 1 2 4 5 -> wanted 1 2 4 5 (3 is not registered, 6 has no
  // depth); 0 gets the floating filter only.
  EXPECT_EQ(p.refined, (std::vector<size_t>{1, 2, 3, 4}));
  EXPECT_EQ(p.floating_only, (std::vector<size_t>{3, 7, 0}));
  EXPECT_EQ(p.num_floating_only_registered, 1u);
  o.annotated_neighbors = 0;
  EXPECT_EQ(PlanSideDepthRefinement(s.frames, s.poses, o, "m", "ROW/front")
                .refined,
            (std::vector<size_t>{2, 4}));
}

TEST(PlanSideDepthRefinement, RejectsBadOptionsAndAnUnregisteredSide) {
  Side8 s;
  SideDepthPlanOptions o;
  o.frames = "some";
  test::ExpectInvalidArgumentNaming(
      [&] { PlanSideDepthRefinement(s.frames, s.poses, o, "m", "R"); },
      "frames");
  o.frames = "all";
  o.annotated_neighbors = -1;
  test::ExpectInvalidArgumentNaming(
      [&] { PlanSideDepthRefinement(s.frames, s.poses, o, "m", "R"); },
      "annotated_neighbors");
  for (auto& p : s.poses) p.reset();
  test::ExpectInputErrorAt(
      "m",
      [&] { PlanSideDepthRefinement(s.frames, s.poses, {}, "m", "ROW/back"); },
      {"no frame of ROW/back with depth is registered"});
}

}  // namespace
}  // namespace treemorph
