#include "colmap_ext/trunk_frame_set.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <opencv2/imgproc.hpp>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {
namespace fs = std::filesystem;
using test::ExpectInputError;

void MakeSet(const std::string& dir) {
  Rig rig;
  rig.color.width = 20;
  rig.color.height = 10;
  rig.color.params = {20, 20, 9.5, 4.5};
  for (const char* sub : {"color", "depth", "annotations"}) {
    fs::create_directories(dir + "/" + sub);
  }
  WriteRig(dir + "/rig.json", rig);
  for (int i = 1; i <= 3; ++i) {
    const std::string stem = "00" + std::to_string(i);
    WriteColorImage(dir + "/color/" + stem + ".png",
                    cv::Mat(10, 20, CV_8UC3, cv::Scalar(1, 2, 3)));
    WriteDepthPng(dir + "/depth/" + stem + ".png",
                  cv::Mat(10, 20, CV_32F, cv::Scalar(0.5 * i)), 0.001);
    LabelMeFile f;
    f.image_width = 20;
    f.image_height = 10;
    LabelMeShape s;
    s.kind = AnnotationKind::kTrunk;
    s.tree_id = std::to_string(200 + i);
    s.points = {{5, 2}, {10, 2}, {10, 8}};
    f.shapes = {s};
    WriteLabelMe(dir + "/annotations/" + stem + ".json", f);
  }
  WriteStringAtomically(dir + "/ground_truth.csv",
                        "frame,tree_id,diameter_m\n001,201,0.05\n\n"
                        "003,203,0.061\n");
}

TEST(TrunkFrameSet, LoadsSyntheticSet) {
  test::TempDir dir;
  MakeSet(dir.path());
  const TrunkFrameSet set = TrunkFrameSet::Load(dir.path());
  ASSERT_EQ(set.frames().size(), 3u);
  EXPECT_TRUE(set.has_ground_truth());
  ASSERT_EQ(set.ground_truth().size(), 2u);
  const TrunkGroundTruth* gt = set.FindGroundTruth("003");
  ASSERT_NE(gt, nullptr);
  EXPECT_EQ(gt->tree_id, "203");
  EXPECT_EQ(gt->diameter_m, 0.061);
  EXPECT_EQ(gt->line, 4);
  EXPECT_EQ(set.FindGroundTruth("002"), nullptr);
  EXPECT_NEAR(set.ReadDepthMetres(set.frames()[2]).at<float>(3, 3), 1.5, 1e-6);
  EXPECT_EQ(set.ReadAnnotation(set.frames()[0])->shapes[0].tree_id, "201");
  fs::remove(dir / "ground_truth.csv");
  EXPECT_FALSE(TrunkFrameSet::Load(dir.path()).has_ground_truth());
}

TEST(TrunkFrameSet, RejectsBadGroundTruthCsv) {
  test::TempDir dir;
  MakeSet(dir.path());
  const std::string gt = dir / "ground_truth.csv";
  auto expect = [&](const std::string& csv,
                    const std::vector<std::string>& needles) {
    WriteStringAtomically(gt, csv);
    std::vector<std::string> all = needles;
    all.push_back(gt);
    ExpectInputError([&] { TrunkFrameSet::Load(dir.path()); }, all);
  };
  expect("frame,tree,diameter_m\n001,201,0.05\n", {"line 1", "header"});
  expect("", {"empty file"});
  expect("frame,tree_id,diameter_m\n001,201,0.05\n002,202\n",
         {"line 3", "expected 3 fields"});
  expect("frame,tree_id,diameter_m\n001,201,5cm\n", {"line 2", "not a number"});
  expect("frame,tree_id,diameter_m\n001,201,-0.05\n",
         {"line 2", "must be positive"});
  expect("frame,tree_id,diameter_m\n001,201,0.05\n001,201,0.05\n",
         {"line 3", "listed twice"});
  expect("frame,tree_id,diameter_m\n004,204,0.05\n",
         {"line 2", "frame \"004\" is not in"});
  expect("frame,tree_id,diameter_m\n001,202,0.05\n",
         {"line 2", "does not match the trunk label \"trunk:201\""});
  expect("frame,tree_id,diameter_m\n001,\"2 01\",0.05\n",
         {"line 2", "invalid tree id"});
  expect("frame,tree_id,diameter_m\n001,\"201,0.05\n",
         {"line 2", "unterminated quote"});
}

TEST(TrunkFrameSet, ColumnOrderIsFree) {
  const auto rows = ParseTrunkGroundTruthCsv(
      "diameter_m,frame,tree_id,note\r\n0.07,\"001\",T-1,\"a, b\"\r\n",
      "x.csv");
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_EQ(rows[0].frame, "001");
  EXPECT_EQ(rows[0].tree_id, "T-1");
  EXPECT_EQ(rows[0].diameter_m, 0.07);
}

TEST(TrunkFrameSet, RealOrchardRow96) {
  const auto real = test::RealDataDir();
  if (!real) GTEST_SKIP() << "no ../shared/data/real (real data not present)";
  const std::string dir = *real + "/orchard-trunks-row96";
  if (!fs::is_directory(dir)) GTEST_SKIP() << dir << " not present";
  const TrunkFrameSet set = TrunkFrameSet::Load(dir);
  // 100 source frames, 028 and 074 dropped (README).
  ASSERT_EQ(set.frames().size(), 98u);
  EXPECT_EQ(set.frames().front().stem, "001");
  EXPECT_EQ(set.frames().back().stem, "100");
  for (const auto& f : set.frames()) {
    EXPECT_NE(f.stem, "028");
    EXPECT_NE(f.stem, "074");
  }
  EXPECT_FALSE(set.rig().has_ir);
  EXPECT_EQ(set.rig().color.width, 640);
  EXPECT_EQ(set.rig().color.height, 480);
  EXPECT_NEAR(set.rig().color.FocalY(), 625.2214, 1e-9);
  EXPECT_EQ(set.rig().depth_scale, 0.001);
  ASSERT_EQ(set.ground_truth().size(), 98u);
  EXPECT_EQ(set.FindGroundTruth("001")->tree_id, "202");
  EXPECT_EQ(set.FindGroundTruth("002")->tree_id, "202");
  EXPECT_EQ(set.FindGroundTruth("100")->tree_id, "300");
  EXPECT_NEAR(set.FindGroundTruth("001")->diameter_m, 0.066493, 1e-12);
  for (const auto& g : set.ground_truth()) {
    // Caliper values 39.5-86.1 mm (README).
    EXPECT_GE(g.diameter_m, 0.0394) << g.frame;
    EXPECT_LE(g.diameter_m, 0.0862) << g.frame;
  }
  // Every frame: one trunk polygon; the median valid depth inside it is a
  // plausible hand-held distance (README: 0.4-1.1 m).
  double min_median = 1e9, max_median = 0;
  for (const auto& f : set.frames()) {
    const auto ann = set.ReadAnnotation(f);
    ASSERT_TRUE(ann.has_value()) << f.stem;
    const auto trunks = ann->ShapesOfKind(AnnotationKind::kTrunk);
    ASSERT_EQ(trunks.size(), 1u) << f.stem;
    EXPECT_EQ(trunks[0]->tree_id, set.FindGroundTruth(f.stem)->tree_id);
    const cv::Mat depth = set.ReadDepthMetres(f);
    ASSERT_EQ(depth.size(), cv::Size(640, 480));
    const cv::Mat color = set.ReadColor(f);
    ASSERT_EQ(color.type(), CV_8UC3);
    cv::Mat mask = cv::Mat::zeros(depth.size(), CV_8U);
    std::vector<cv::Point> poly;
    for (const auto& p : trunks[0]->points) {
      poly.emplace_back(cvRound(p.x()), cvRound(p.y()));
    }
    cv::fillPoly(mask, std::vector<std::vector<cv::Point>>{poly}, 255);
    std::vector<float> values;
    const cv::Rect box = cv::boundingRect(poly) & cv::Rect(0, 0, 640, 480);
    for (int r = box.y; r < box.y + box.height; ++r) {
      for (int c = box.x; c < box.x + box.width; ++c) {
        if (mask.at<uchar>(r, c) && depth.at<float>(r, c) > 0) {
          values.push_back(depth.at<float>(r, c));
        }
      }
    }
    ASSERT_GT(values.size(), 50u) << f.stem;
    std::nth_element(values.begin(), values.begin() + values.size() / 2,
                     values.end());
    const double median = values[values.size() / 2];
    EXPECT_GT(median, 0.2) << f.stem;
    EXPECT_LT(median, 3.0) << f.stem;
    min_median = std::min(min_median, median);
    max_median = std::max(max_median, median);
  }
  std::cout << "trunk depth medians: " << min_median << " - " << max_median
            << " m" << std::endl;
}

}  // namespace
}  // namespace treemorph
