// Integration test of `treemorph validate_row` on a tiny row written by the
// test, and on corrupted copies of it.

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/row_dataset.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {
namespace fs = std::filesystem;

constexpr int kW = 40, kH = 30;

LabelMeShape Shape(AnnotationKind kind, const std::string& id,
                   const std::string& type,
                   std::vector<Eigen::Vector2d> points) {
  LabelMeShape s;
  s.kind = kind;
  s.tree_id = id;
  s.shape_type = type;
  s.points = std::move(points);
  return s;
}

void MakeRow(const std::string& row) {
  fs::create_directories(row);
  Rig rig;
  rig.color.model = CameraModelId::kOpenCv;
  rig.color.width = kW;
  rig.color.height = kH;
  rig.color.params = {35, 35, 19.5, 14.5, 0.01, 0, 0, 0};
  rig.has_ir = true;
  rig.ir = rig.color;
  rig.ir_from_color.translation = Eigen::Vector3d(-0.05, 0, 0);
  rig.stereo_baseline_m = 0.05;
  WriteRig(row + "/rig.json", rig);
  for (const std::string side : {"front", "back"}) {
    for (const char* sub : {"color", "depth", "annotations"}) {
      fs::create_directories(row + "/" + side + "/" + sub);
    }
    for (int i = 0; i < 3; ++i) {
      const std::string stem = "00000" + std::to_string(i);
      WriteColorImage(row + "/" + side + "/color/" + stem + ".png",
                      cv::Mat(kH, kW, CV_8UC3, cv::Scalar(10 * i, 50, 90)));
      WriteDepthPng(row + "/" + side + "/depth/" + stem + ".png",
                    cv::Mat(kH, kW, CV_32F, cv::Scalar(1.0 + 0.2 * i)), 0.001);
    }
    LabelMeFile f;
    f.image_width = kW;
    f.image_height = kH;
    f.shapes = {Shape(AnnotationKind::kTrunk, "T-1", "polygon",
                      {{10, 5}, {15, 5}, {15, 20}, {10, 20}}),
                Shape(AnnotationKind::kGround, "T-1", "rectangle",
                      {{0, 25}, {39.5, 29.5}})};
    if (side == "front") {
      f.shapes.push_back(Shape(AnnotationKind::kTrunk, "T-2", "polygon",
                               {{25, 5}, {30, 5}, {30, 20}}));
    }
    WriteLabelMe(row + "/" + side + "/annotations/000001.json", f);
  }
  GroundTruth gt;
  GroundTruthTree t;
  t.id = "T-1";
  t.height_m = 2.2;
  gt.trees = {t};
  WriteGroundTruth(row + "/ground_truth.json", gt);
}

test::CommandResult ValidateRow(const std::string& row,
                                const std::string& extra = "") {
  return test::RunCommand(test::ShellQuote(test::TreemorphExecutable()) +
                          " validate_row --row_path " + test::ShellQuote(row) +
                          extra);
}

void ExpectContains(const std::string& text, const std::string& needle) {
  EXPECT_NE(text.find(needle), std::string::npos)
      << "\"" << needle << "\" not in:\n"
      << text;
}

TEST(ValidateRow, PrintsSummaryOfGoodRow) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  const auto r = ValidateRow(row);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  ExpectContains(r.output, "rig: color OPENCV 40x30, ir OPENCV");
  ExpectContains(r.output,
                 "front: 3 frames (3 with depth), 1 annotated; 2 trunk "
                 "polygons (trees T-1 T-2), 1 ground shapes (trees T-1)");
  ExpectContains(r.output,
                 "back: 3 frames (3 with depth), 1 annotated; 1 trunk "
                 "polygons (trees T-1), 1 ground shapes (trees T-1)");
  ExpectContains(r.output, "trees with trunk polygons on both sides: T-1\n");
  ExpectContains(r.output, "ground truth: yes (1 trees)");
  ExpectContains(r.output, "ok");

  fs::remove(row + "/ground_truth.json");
  const auto r2 = ValidateRow(row);
  ASSERT_EQ(r2.exit_code, 0) << r2.output;
  ExpectContains(r2.output, "ground truth: no");
}

TEST(ValidateRow, DepthOfAnotherSizeIsNamed) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  const std::string depth = row + "/back/depth/000002.png";
  WriteDepthPng(depth, cv::Mat(kH, kW - 1, CV_32F, cv::Scalar(1.0)), 0.001);
  const auto r = ValidateRow(row);
  EXPECT_NE(r.exit_code, 0);
  ExpectContains(r.output, "error: " + depth + ": ");
  ExpectContains(r.output, "39x30");
}

TEST(ValidateRow, CorruptDepthBodyIsFoundByDecoding) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  // A valid 16-bit PNG header followed by garbage: passes the header check
  // of Load, fails when validate_row decodes it.
  const std::string depth = row + "/front/depth/000001.png";
  std::string bytes = ReadFileToString(depth);
  bytes.resize(40);
  bytes += std::string(64, 'x');
  WriteStringAtomically(depth, bytes);
  const auto r = ValidateRow(row);
  EXPECT_NE(r.exit_code, 0);
  ExpectContains(r.output, "error: " + depth + ": ");
}

TEST(ValidateRow, MissingDepthAndItsOption) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  fs::remove(row + "/front/depth/000000.png");
  const auto r = ValidateRow(row);
  EXPECT_EQ(r.exit_code, 1);
  ExpectContains(r.output, "error: " + row + "/front/color/000000.png: ");
  ExpectContains(r.output, "has no depth frame");
  const auto ok = ValidateRow(row, " --allow_missing_depth 1");
  ASSERT_EQ(ok.exit_code, 0) << ok.output;
  ExpectContains(ok.output, "front: 3 frames (2 with depth)");
}

TEST(ValidateRow, BadAnnotationAndRig) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  const std::string ann = row + "/back/annotations/000001.json";
  WriteStringAtomically(ann, "{\"shapes\": [}");
  auto r = ValidateRow(row);
  EXPECT_EQ(r.exit_code, 1);
  ExpectContains(r.output, "error: " + ann + ": malformed JSON");

  WriteStringAtomically(row + "/rig.json", "{}");
  r = ValidateRow(row);
  EXPECT_EQ(r.exit_code, 1);
  ExpectContains(r.output, "error: " + row + "/rig.json: missing field color");
}

TEST(ValidateRow, BadOptions) {
  auto r = test::RunCommand(test::ShellQuote(test::TreemorphExecutable()) +
                            " validate_row");
  EXPECT_EQ(r.exit_code, 2);
  ExpectContains(r.output, "row_path");
  test::TempDir dir;
  r = ValidateRow(dir / "no_such_row");
  EXPECT_EQ(r.exit_code, 1);
  ExpectContains(r.output, "no_such_row");
}

}  // namespace
}  // namespace treemorph
