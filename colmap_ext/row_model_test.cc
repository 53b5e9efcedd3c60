#include "colmap_ext/row_model.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/core.hpp>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {
namespace fs = std::filesystem;

constexpr int kW = 16, kH = 12;

// ROW with 3 front frames (depth 1.0, 1.1, 1.2 m) and 2 back frames.
void MakeRow(const std::string& row) {
  fs::create_directories(row);
  Rig rig;
  rig.color.model = CameraModelId::kPinhole;
  rig.color.width = kW;
  rig.color.height = kH;
  rig.color.params = {15.0, 15.0, 7.5, 5.5};
  rig.ir = rig.color;
  rig.depth_scale = 0.001;
  WriteRig(row + "/rig.json", rig);
  for (const std::string side : {"front", "back"}) {
    fs::create_directories(row + "/" + side + "/color");
    fs::create_directories(row + "/" + side + "/depth");
    for (int i = 0; i < (side == "front" ? 3 : 2); ++i) {
      const std::string stem = "00000" + std::to_string(i);
      WriteColorImage(row + "/" + side + "/color/" + stem + ".png",
                      cv::Mat(kH, kW, CV_8UC3, cv::Scalar(40, 120, 200)));
      WriteDepthPng(row + "/" + side + "/depth/" + stem + ".png",
                    cv::Mat(kH, kW, CV_32F, cv::Scalar(1.0 + 0.1 * i)), 0.001);
    }
  }
}

ModelImage Image(image_t id, const std::string& name, double x) {
  ModelImage image;
  image.image_id = id;
  image.name = name;
  image.cam_from_world =
      Rigid3d(Eigen::Matrix3d::Identity(), Eigen::Vector3d(x, 0, 0));
  return image;
}

TEST(FramePosesFromModel, MatchesImagesToFramesByStem) {
  test::TempDir dir;
  MakeRow(dir / "row");
  const RowDataset row = RowDataset::Load(dir / "row");
  Reconstruction model;
  model.images.push_back(Image(1, "000002.png", 0.5));
  model.images.push_back(Image(2, "000000.png", -0.25));
  const auto poses = FramePosesFromModel(row.frames(Side::kFront), model, "m");
  ASSERT_EQ(poses.size(), 3u);
  ASSERT_TRUE(poses[0] && poses[2]);
  EXPECT_FALSE(poses[1].has_value());
  // world_from_camera: the inverse of the model's cam_from_world.
  EXPECT_TRUE(poses[0]->translation.isApprox(Eigen::Vector3d(0.25, 0, 0)));
  EXPECT_TRUE(poses[2]->translation.isApprox(Eigen::Vector3d(-0.5, 0, 0)));

  model.images.push_back(Image(3, "sub/000002.jpg", 0.0));
  test::ExpectInputErrorAt(
      "m", [&] { FramePosesFromModel(row.frames(Side::kFront), model, "m"); },
      {"two images share the file stem \"000002\""});
}

TEST(RequireImagesAreFramesOfSide, NamesTheModelAndAForeignImage) {
  test::TempDir dir;
  MakeRow(dir / "row");
  const RowDataset row = RowDataset::Load(dir / "row");
  Reconstruction model;
  model.images.push_back(Image(1, "000002.png", 0.0));
  EXPECT_NO_THROW(RequireImagesAreFramesOfSide(row, Side::kFront, model, "m"));
  // The back has frames 000000-000001 only.
  test::ExpectInputErrorAt(
      "m", [&] { RequireImagesAreFramesOfSide(row, Side::kBack, model, "m"); },
      {"1 of 1 model images are not frames of", "000002.png",
       "wrong side or row?"});
}

TEST(RowDepthProvider, ReadsTheNamedFramesDepthAndCountsUnknownImages) {
  test::TempDir dir;
  MakeRow(dir / "row");
  const RowDataset row = RowDataset::Load(dir / "row");
  size_t unknown = 0;
  const DepthProvider depth = RowDepthProvider(row, Side::kFront, &unknown);
  const cv::Mat d = depth(Image(1, "000001.png", 0.0));
  ASSERT_EQ(d.type(), CV_32F);
  EXPECT_NEAR(d.at<float>(3, 4), 1.1, 1e-6);
  EXPECT_TRUE(depth(Image(2, "000007.png", 0.0)).empty());
  EXPECT_EQ(unknown, 1u);
}

TEST(LoadMergedSide, TakesTheSidesImagesInStemOrderAndPrefersRefinedDepth) {
  test::TempDir dir;
  MakeRow(dir / "row");
  const RowDataset row = RowDataset::Load(dir / "row");
  Reconstruction merged;
  merged.images.push_back(Image(1, "front/000002.png", 2.0));
  merged.images.push_back(Image(2, "back/000000.png", 9.0));
  merged.images.push_back(Image(3, "front/000000.png", 1.0));
  const std::string ws = dir / "ws";
  fs::create_directories(ws + "/front/depth_refined");
  WriteDepthPng(ws + "/front/depth_refined/000002.png",
                cv::Mat(kH, kW, CV_32F, cv::Scalar(0.7)), 0.001);
  const MergedSide s =
      LoadMergedSide(row, Side::kFront, merged, "merged", ws, "depth_refined");
  ASSERT_EQ(s.frames.size(), 2u);
  EXPECT_EQ(s.frames[0]->stem, "000000");
  EXPECT_EQ(s.frames[1]->stem, "000002");
  EXPECT_EQ(s.cam_from_worlds[1].translation.x(), 2.0);
  EXPECT_TRUE(s.use_refined);
  size_t fallback = 0;
  EXPECT_NEAR(s.Depth(1, &fallback).at<float>(0, 0), 0.7, 1e-6);  // refined
  EXPECT_NEAR(s.Depth(0, &fallback).at<float>(0, 0), 1.0, 1e-6);  // raw
  EXPECT_EQ(fallback, 1u);

  merged.images.push_back(Image(4, "front/000009.png", 0.0));
  test::ExpectInputErrorAt(
      "merged",
      [&] {
        LoadMergedSide(row, Side::kFront, merged, "merged", ws, "depth_refined");
      },
      {"front/000009.png", "is not a frame of"});
}

}  // namespace
}  // namespace treemorph
