#include "colmap_ext/labelme.h"

#include <gtest/gtest.h>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

std::string MakeFile(const std::string& shapes, int w = 64, int h = 48) {
  return R"({"version": "5.3.1", "flags": {"tape_visible": true}, "shapes": [)" +
         shapes + R"(], "imagePath": "../color/000001.png", "imageData": null,
         "imageHeight": )" +
         std::to_string(h) + R"(, "imageWidth": )" + std::to_string(w) + "}";
}

std::string Shape(const std::string& label, const std::string& points,
                  const std::string& type = "polygon",
                  const std::string& flags = "{}") {
  return R"({"label": ")" + label + R"(", "points": )" + points +
         R"(, "group_id": null, "shape_type": ")" + type + R"(", "flags": )" +
         flags + "}";
}

const char kTriangle[] = "[[10, 10], [20, 10], [15, 30]]";

void ExpectLabelMeError(const std::string& text,
                        const std::vector<std::string>& needles) {
  const std::string path = "/row/front/annotations/000001.json";
  SCOPED_TRACE(text);
  test::ExpectInputErrorAt(
      path, [&] { ParseLabelMe(text, path); }, needles);
}

TEST(TreeId, Validity) {
  EXPECT_TRUE(IsValidTreeId("T-07"));
  EXPECT_TRUE(IsValidTreeId("202"));
  EXPECT_TRUE(IsValidTreeId(std::string(64, 'a')));
  EXPECT_FALSE(IsValidTreeId(std::string(65, 'a')));
  EXPECT_FALSE(IsValidTreeId(""));
  EXPECT_FALSE(IsValidTreeId("T 07"));
  EXPECT_FALSE(IsValidTreeId("T\t07"));
  EXPECT_FALSE(IsValidTreeId("T\n"));
}

TEST(LabelMe, ParsesTrunkGroundAndOther) {
  const std::string text =
      MakeFile(Shape("trunk:T-07", kTriangle) + "," +
               Shape("ground:T-07", "[[0, 40], [63.5, 47.5]]", "rectangle",
                     R"({"proposal": true})") +
               "," + Shape("leaf", "[[1, 1]]", "point"));
  const LabelMeFile f = ParseLabelMe(text, "a.json");
  EXPECT_EQ(f.image_width, 64);
  EXPECT_EQ(f.image_height, 48);
  EXPECT_EQ(f.image_path, "../color/000001.png");
  ASSERT_EQ(f.shapes.size(), 3u);
  EXPECT_EQ(f.shapes[0].kind, AnnotationKind::kTrunk);
  EXPECT_EQ(f.shapes[0].tree_id, "T-07");
  EXPECT_EQ(f.shapes[0].label, "trunk:T-07");
  ASSERT_EQ(f.shapes[0].points.size(), 3u);
  EXPECT_EQ(f.shapes[0].points[2], Eigen::Vector2d(15, 30));
  EXPECT_FALSE(f.shapes[0].is_proposal);
  EXPECT_EQ(f.shapes[1].kind, AnnotationKind::kGround);
  EXPECT_EQ(f.shapes[1].shape_type, "rectangle");
  EXPECT_TRUE(f.shapes[1].is_proposal);
  EXPECT_EQ(f.shapes[2].kind, AnnotationKind::kOther);
  EXPECT_TRUE(f.shapes[2].tree_id.empty());
  EXPECT_EQ(f.ShapesOfKind(AnnotationKind::kTrunk).size(), 1u);
  EXPECT_EQ(f.ShapesOfKind(AnnotationKind::kGround).size(), 1u);
}

TEST(LabelMe, WriteReadRoundTrip) {
  test::TempDir dir;
  LabelMeFile f;
  f.image_path = "../color/000003.png";
  f.image_width = 640;
  f.image_height = 480;
  LabelMeShape trunk;
  trunk.kind = AnnotationKind::kTrunk;  // label composed by the writer
  trunk.tree_id = "T-01";
  trunk.shape_type = "polygon";
  trunk.points = {
      {0.1 + 0.2, 1.0 / 3.0}, {639.5, 0}, {639.5, 479.5}, {-0.5, -0.5}};
  trunk.is_proposal = true;
  trunk.group_id = 4;
  trunk.description = "band rows 400-420";
  LabelMeShape ground;
  ground.label = "ground:T-01";
  ground.kind = AnnotationKind::kGround;
  ground.tree_id = "T-01";
  ground.shape_type = "point";
  ground.points = {{100, 400}};
  f.shapes = {trunk, ground};
  const std::string path = dir / "000003.json";
  WriteLabelMe(path, f);
  const LabelMeFile g = ReadLabelMe(path);
  EXPECT_EQ(g.image_path, f.image_path);
  EXPECT_EQ(g.image_width, 640);
  EXPECT_EQ(g.image_height, 480);
  ASSERT_EQ(g.shapes.size(), 2u);
  EXPECT_EQ(g.shapes[0].label, "trunk:T-01");
  EXPECT_EQ(g.shapes[0].kind, AnnotationKind::kTrunk);
  EXPECT_EQ(g.shapes[0].points, trunk.points);  // exact doubles
  EXPECT_TRUE(g.shapes[0].is_proposal);
  EXPECT_EQ(g.shapes[0].group_id, std::optional<int>(4));
  EXPECT_EQ(g.shapes[0].description, trunk.description);
  EXPECT_EQ(g.shapes[1].kind, AnnotationKind::kGround);
  EXPECT_EQ(g.shapes[1].points, ground.points);
  EXPECT_FALSE(g.shapes[1].is_proposal);
  // Standard LabelMe keys are present.
  const std::string text = ReadFileToString(path);
  for (const char* key :
       {"\"version\"", "\"flags\"", "\"shapes\"", "\"imagePath\"",
        "\"imageData\": null", "\"imageHeight\"", "\"imageWidth\"",
        "\"group_id\"", "\"shape_type\""}) {
    EXPECT_NE(text.find(key), std::string::npos) << key;
  }
}

TEST(LabelMe, PointsOnTheBorderTolerance) {
  // [-0.5, w-0.5] is inside; just beyond is outside.
  EXPECT_NO_THROW(ParseLabelMe(
      MakeFile(Shape("trunk:A", "[[-0.5, -0.5], [63.5, -0.5], [63.5, 47.5]]")),
      "a.json"));
  ExpectLabelMeError(
      MakeFile(Shape("trunk:A", "[[-0.51, 0], [10, 0], [10, 10]]")),
      {"shape 0", "trunk:A", "point 0", "outside"});
  ExpectLabelMeError(
      MakeFile(Shape("trunk:A", kTriangle) + "," +
               Shape("ground:A", "[[10, 10], [64, 20]]", "rectangle")),
      {"shape 1", "ground:A", "point 1", "outside the 64x48 image"});
  ExpectLabelMeError(
      MakeFile(Shape("trunk:A", "[[10, 10], [20, 48], [15, 30]]")),
      {"shape 0", "outside"});
}

TEST(LabelMe, RejectsBadShapes) {
  ExpectLabelMeError(MakeFile(Shape("trunk:T-07", "[[10, 10], [20, 10]]")),
                     {"shape 0", "trunk:T-07", "at least 3 points", "got 2"});
  ExpectLabelMeError(
      MakeFile(Shape("trunk:T-07", "[[10, 10], [20, 20]]", "rectangle")),
      {"shape 0", "must be a polygon"});
  ExpectLabelMeError(MakeFile(Shape("trunk:", kTriangle)),
                     {"shape 0", "empty tree id"});
  ExpectLabelMeError(MakeFile(Shape("ground:", kTriangle)),
                     {"shape 0", "empty tree id"});
  ExpectLabelMeError(MakeFile(Shape("trunk:T 07", kTriangle)),
                     {"shape 0", "invalid tree id"});
  ExpectLabelMeError(
      MakeFile(
          Shape("trunk:A", kTriangle) + "," +
          Shape("ground:A", "[[1, 1], [2, 2], [3, 3], [4, 4]]", "rectangle")),
      {"shape 1", "rectangle needs 2 points"});
  ExpectLabelMeError(MakeFile(Shape("trunk:A", "[[1, 1], [2], [3, 3]]")),
                     {"shape 0", "point 1", "[x, y]"});
}

TEST(LabelMe, RejectsMalformedFiles) {
  ExpectLabelMeError("{\"shapes\": [", {"malformed JSON"});
  ExpectLabelMeError(R"({"imageWidth": 64, "imageHeight": 48})",
                     {"missing field shapes"});
  ExpectLabelMeError(R"({"shapes": [], "imageHeight": 48})",
                     {"missing field imageWidth"});
  ExpectLabelMeError(R"({"shapes": [], "imageWidth": 48})",
                     {"missing field imageHeight"});
  ExpectLabelMeError(R"({"shapes": [], "imageWidth": 0, "imageHeight": 48})",
                     {"positive"});
  ExpectLabelMeError(MakeFile(R"({"points": [[1, 1]]})"),
                     {"missing field shapes[0].label"});
}

TEST(LabelMe, ReadNamesTheFile) {
  test::TempDir dir;
  const std::string path = dir / "000009.json";
  WriteStringAtomically(path, MakeFile(Shape("trunk:A", "[[1, 1], [2, 2]]")));
  try {
    ReadLabelMe(path);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.path(), path);
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos);
  }
}

}  // namespace
}  // namespace treemorph
