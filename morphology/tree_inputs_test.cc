#include "morphology/tree_inputs.h"

#include <gtest/gtest.h>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

TEST(TreeInputsTest, ParsesAndRoundTrips) {
  const std::string text = R"({
    "frame": "merged",
    "trees": [
      {"id": "T-01", "trunk": {"point": [0, 0, 0.3], "axis": [0, 0, 2],
                               "radius_m": 0.03, "diameter_m": 0.061,
                               "diameter_front_m": 0.062},
       "ground": {"point": [0, 0, 0], "normal": [0, 0, -1]},
       "ground_front": {"point": [0, 0, -0.02], "normal": [0, 0, 1]},
       "ground_back": {"point": [0, 0, 0.02], "normal": [0, 0, -1]},
       "pole": {"point": [0.2, 0, 0], "radius_m": 0.04},
       "canopy_base_height_m": 0.7},
      {"id": "T-02", "trunk": {"point": [1, 0, 0.3]}}
    ]})";
  const auto trees = ParseTreeInputs(text, "trees.json");
  ASSERT_EQ(trees.size(), 2u);
  EXPECT_EQ(trees[0].seed.id, "T-01");
  EXPECT_EQ(trees[0].seed.trunk_axis, Eigen::Vector3d(0, 0, 1));
  // The ground normal is flipped to point up (along the trunk).
  EXPECT_EQ(trees[0].seed.ground->normal, Eigen::Vector3d(0, 0, 1));
  EXPECT_EQ(*trees[0].trunk_diameter_m, 0.061);
  EXPECT_FALSE(trees[0].trunk_diameter_back_m);
  EXPECT_EQ(trees[0].seed.pole->radius_m, 0.04);
  EXPECT_EQ(*trees[0].canopy_base_height_m, 0.7);
  EXPECT_FALSE(trees[1].seed.ground);
  ASSERT_TRUE(trees[0].ground_front && trees[0].ground_back);
  EXPECT_EQ(trees[0].ground_back->normal, Eigen::Vector3d(0, 0, 1));
  EXPECT_FALSE(trees[1].ground_front);
  const auto again = ParseTreeInputs(TreeInputsToJson(trees), "x.json");
  ASSERT_EQ(again.size(), 2u);
  EXPECT_EQ(again[0].seed.trunk_point, trees[0].seed.trunk_point);
  EXPECT_EQ(*again[0].trunk_diameter_front_m, 0.062);
  EXPECT_EQ(again[0].seed.pole->point, trees[0].seed.pole->point);
  ASSERT_TRUE(again[0].ground_back);
  EXPECT_EQ(again[0].ground_back->point, Eigen::Vector3d(0, 0, 0.02));
}

TEST(TreeInputsTest, BadFilesAreRejectedNamingFileAndField) {
  test::TempDir dir("morph_inputs");
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"malformed.json", "{"},
      {"notrees.json", R"({"frame": "merged"})"},
      {"empty.json", R"({"trees": []})"},
      {"noid.json", R"({"trees": [{"trunk": {"point": [0,0,0]}}]})"},
      {"space.json",
       R"({"trees": [{"id": "T 1", "trunk": {"point": [0,0,0]}}]})"},
      {"dup.json", R"({"trees": [{"id": "A", "trunk": {"point": [0,0,0]}},
                                 {"id": "A", "trunk": {"point": [1,0,0]}}]})"},
      {"notrunk.json", R"({"trees": [{"id": "A"}]})"},
      {"badpoint.json",
       R"({"trees": [{"id": "A", "trunk": {"point": [0,0]}}]})"},
      {"zeroaxis.json",
       R"({"trees": [{"id": "A", "trunk": {"point": [0,0,0], "axis": [0,0,0]}}]})"},
      {"negradius.json",
       R"({"trees": [{"id": "A", "trunk": {"point": [0,0,0], "radius_m": -1}}]})"},
      {"groundnotobject.json",
       R"({"trees": [{"id": "A", "trunk": {"point": [0,0,0]},
                     "ground_back": [0,0,1]}]})"},
      {"polenoradius.json",
       R"({"trees": [{"id": "A", "trunk": {"point": [0,0,0]},
                     "pole": {"point": [0,0,0]}}]})"},
  };
  for (const auto& [name, text] : bad) {
    WriteStringAtomically(dir / name, text);
    try {
      ReadTreeInputs(dir / name);
      ADD_FAILURE() << name << " accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos)
          << e.what();
    }
  }
  EXPECT_THROW(ReadTreeInputs(dir / "missing.json"), InputError);

  // A well-formed ground that is no ground for its trunk (a failed fit, its
  // normal more than 60 degrees from the axis) is that tree's problem: the
  // tree goes without it, the others keep theirs.
  WriteStringAtomically(dir / "sideground.json", R"({"trees": [
      {"id": "A", "trunk": {"point": [0,0,0]},
       "ground": {"point": [0,0,0], "normal": [1,0,0]},
       "ground_back": {"point": [0,0,0], "normal": [0,1,0.2]}},
      {"id": "B", "trunk": {"point": [1,0,0]},
       "ground": {"point": [1,0,0], "normal": [0,0,1]},
       "ground_back": {"point": [1,0,0], "normal": [0,0,1]}}]})");
  const std::vector<TreeInput> t = ReadTreeInputs(dir / "sideground.json");
  ASSERT_EQ(t.size(), 2u);
  EXPECT_FALSE(t[0].seed.ground);
  EXPECT_FALSE(t[0].ground_back);
  EXPECT_EQ(t[0].rejected_grounds,
            (std::vector<std::string>{"ground", "ground_back"}));
  EXPECT_TRUE(t[1].seed.ground && t[1].ground_back);
  EXPECT_TRUE(t[1].rejected_grounds.empty());
}

}  // namespace
}  // namespace treemorph
