#include "colmap_ext/ground_truth.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

const char kGroundTruth[] = R"({
  "world": "row frame: x along the row, z up",
  "generator": {"name": "synth", "seed": 7},
  "trees": [
    {"id": "T-01",
     "trunk": {"base": [0.0, 0.0, 0.0], "axis": [0, 0, 1.0004],
               "diameter_m": 0.061, "measurement_height_m": 0.30,
               "lean_deg": 2.5},
     "height_m": 2.31,
     "canopy": {"volume_m3": 1.41, "convex_hull_volume_m3": 1.95,
                "width_m": 1.2},
     "ground": {"point": [0, 0, -0.01], "normal": [0, 0, 1]},
     "species": "apple"},
    {"id": "T-02", "trunk": {"diameter_m": 0.07}}
  ],
  "cameras": {
    "front": [{"frame": "000000",
               "world_from_camera": {"rotation": [[1, 0, 0], [0, 0, 1], [0, -1, 0]],
                                     "translation": [0.5, -1.5, 0.8]}}],
    "back": []
  }
})";

void ExpectGtError(const std::string& text, const std::string& needle) {
  const std::string path = "/row/ground_truth.json";
  SCOPED_TRACE(text);
  test::ExpectInputErrorAt(path, [&] { ParseGroundTruth(text, path); },
                           {needle});
}

std::string Replace(std::string s, const std::string& from,
                    const std::string& to) {
  const size_t pos = s.find(from);
  EXPECT_NE(pos, std::string::npos) << from;
  if (pos != std::string::npos) s.replace(pos, from.size(), to);
  return s;
}

TEST(GroundTruth, ParsesContractExample) {
  const GroundTruth gt = ParseGroundTruth(kGroundTruth, "gt.json");
  ASSERT_EQ(gt.trees.size(), 2u);
  const GroundTruthTree& t = gt.trees[0];
  EXPECT_EQ(t.id, "T-01");
  ASSERT_TRUE(t.trunk.has_value());
  EXPECT_TRUE(t.trunk->has_geometry);
  // Axis within 1e-3 of unit length is normalised.
  EXPECT_NEAR(t.trunk->axis.norm(), 1.0, 1e-15);
  EXPECT_EQ(*t.trunk->diameter_m, 0.061);
  EXPECT_EQ(*t.trunk->measurement_height_m, 0.30);
  EXPECT_EQ(*t.height_m, 2.31);
  EXPECT_EQ(*t.canopy_volume_m3, 1.41);
  EXPECT_EQ(*t.canopy_convex_hull_volume_m3, 1.95);
  ASSERT_TRUE(t.ground.has_value());
  EXPECT_EQ(t.ground->point, Eigen::Vector3d(0, 0, -0.01));
  // Unknown fields kept, known ones removed from extra_json.
  const auto extra = nlohmann::json::parse(t.extra_json);
  EXPECT_EQ(extra["species"], "apple");
  EXPECT_EQ(extra["canopy"]["width_m"], 1.2);
  EXPECT_EQ(extra["trunk"]["lean_deg"], 2.5);
  EXPECT_FALSE(extra["canopy"].contains("volume_m3"));
  EXPECT_FALSE(extra.contains("ground"));
  EXPECT_FALSE(extra.contains("height_m"));
  EXPECT_EQ(nlohmann::json::parse(gt.extra_json)["generator"]["seed"], 7);

  const GroundTruthTree* t2 = gt.FindTree("T-02");
  ASSERT_NE(t2, nullptr);
  EXPECT_FALSE(t2->trunk->has_geometry);
  EXPECT_FALSE(t2->trunk->measurement_height_m.has_value());
  EXPECT_FALSE(t2->height_m.has_value());
  EXPECT_FALSE(t2->ground.has_value());
  EXPECT_TRUE(t2->extra_json.empty());
  EXPECT_EQ(gt.FindTree("T-03"), nullptr);

  ASSERT_EQ(gt.cameras.at("front").size(), 1u);
  EXPECT_TRUE(gt.cameras.at("back").empty());
  const GroundTruthCamera& cam = gt.cameras.at("front")[0];
  EXPECT_EQ(cam.frame, "000000");
  // Camera z (forward) looks along world +y: R * (0,0,1) = (0, 1, 0).
  EXPECT_TRUE((cam.world_from_camera * Eigen::Vector3d(0, 0, 1))
                  .isApprox(Eigen::Vector3d(0.5, -0.5, 0.8), 1e-15));
}

TEST(GroundTruth, RoundTripKeepsValuesAndExtras) {
  test::TempDir dir;
  const GroundTruth gt = ParseGroundTruth(kGroundTruth, "gt.json");
  const std::string path = dir / "ground_truth.json";
  WriteGroundTruth(path, gt);
  const GroundTruth back = ReadGroundTruth(path);
  ASSERT_EQ(back.trees.size(), 2u);
  EXPECT_EQ(back.trees[0].trunk->axis, gt.trees[0].trunk->axis);
  EXPECT_EQ(*back.trees[0].trunk->diameter_m, 0.061);
  EXPECT_EQ(back.trees[0].extra_json, gt.trees[0].extra_json);
  EXPECT_EQ(back.extra_json, gt.extra_json);
  EXPECT_EQ(back.cameras.at("front")[0].world_from_camera.translation,
            Eigen::Vector3d(0.5, -1.5, 0.8));
  // Unknown values are left out, never written as zeros.
  const auto j = nlohmann::json::parse(ReadFileToString(path));
  const auto& t2 = j["trees"][1];
  EXPECT_FALSE(t2.contains("height_m"));
  EXPECT_FALSE(t2.contains("canopy"));
  EXPECT_FALSE(t2.contains("ground"));
  EXPECT_FALSE(t2["trunk"].contains("base"));
  EXPECT_FALSE(t2["trunk"].contains("measurement_height_m"));
  EXPECT_EQ(j["trees"][0]["canopy"]["width_m"], 1.2);
  EXPECT_EQ(j["trees"][0]["canopy"]["volume_m3"], 1.41);
  // Byte-identical on a second write.
  WriteGroundTruth(dir / "again.json", back);
  EXPECT_EQ(ReadFileToString(path), ReadFileToString(dir / "again.json"));
}

TEST(GroundTruth, GeneratorExtrasAreMerged) {
  GroundTruth gt;
  GroundTruthTree tree;
  tree.id = "A";
  tree.height_m = 2.0;
  tree.extra_json = R"({"canopy_width_m": 1.3, "height_m": 99})";
  gt.trees.push_back(tree);
  const auto j = nlohmann::json::parse(GroundTruthToJson(gt));
  EXPECT_EQ(j["trees"][0]["canopy_width_m"], 1.3);
  EXPECT_EQ(j["trees"][0]["height_m"], 2.0);  // modelled field wins
  gt.trees[0].extra_json = "[1]";
  EXPECT_THROW(GroundTruthToJson(gt), std::invalid_argument);
}

TEST(GroundTruth, RejectsBadFiles) {
  ExpectGtError("{\"trees\": [", "malformed JSON");
  ExpectGtError(Replace(kGroundTruth, "[[1, 0, 0], [0, 0, 1], [0, -1, 0]]",
                        "[[1, 0, 0], [0, 0, 1], [0, 1, 0]]"),
                "not a rotation matrix");
  ExpectGtError(Replace(kGroundTruth, "[[1, 0, 0], [0, 0, 1], [0, -1, 0]]",
                        "[[1, 0, 0], [0, 0, 1.01], [0, -1, 0]]"),
                "not a rotation matrix");
  ExpectGtError(Replace(kGroundTruth, "[0, 0, 1.0004]", "[0, 0, 1.002]"),
                "tree T-01.trunk.axis must be a unit vector");
  ExpectGtError(
      Replace(kGroundTruth, "\"normal\": [0, 0, 1]", "\"normal\": [0, 0, 0]"),
      "ground.normal must be a unit vector");
  ExpectGtError(Replace(kGroundTruth, "\"id\": \"T-02\"", "\"id\": \"T-01\""),
                "duplicate tree id \"T-01\"");
  ExpectGtError(Replace(kGroundTruth, "\"id\": \"T-02\"", "\"id\": \"T 02\""),
                "not a valid tree id");
  ExpectGtError(Replace(kGroundTruth, "\"id\": \"T-02\", ", ""),
                "missing field trees[1].id");
  ExpectGtError(
      Replace(kGroundTruth, "\"diameter_m\": 0.07", "\"diameter_m\": 0"),
      "diameter_m must be positive");
  ExpectGtError(Replace(kGroundTruth, "\"back\": []", "\"left\": []"),
                "unknown side \"left\"");
  ExpectGtError(Replace(kGroundTruth, "\"base\": [0.0, 0.0, 0.0], ", ""),
                "both base and axis");
}

}  // namespace
}  // namespace treemorph
