#include "colmap_ext/row_dataset.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {
namespace fs = std::filesystem;
using test::ExpectInputError;

constexpr int kW = 32, kH = 24;

Rig TinyRig() {
  Rig rig;
  rig.color.model = CameraModelId::kPinhole;
  rig.color.width = kW;
  rig.color.height = kH;
  rig.color.params = {30.0, 30.0, 15.5, 11.5};
  rig.ir = rig.color;
  rig.depth_scale = 0.001;
  return rig;
}

cv::Mat Colour(int w = kW, int h = kH) {
  cv::Mat c(h, w, CV_8UC3, cv::Scalar(40, 120, 200));
  return c;
}

cv::Mat DepthMetres(double z, int w = kW, int h = kH) {
  return cv::Mat(h, w, CV_32F, cv::Scalar(z));
}

LabelMeFile TrunkAnnotation(const std::string& tree_id) {
  LabelMeFile f;
  f.image_width = kW;
  f.image_height = kH;
  LabelMeShape s;
  s.kind = AnnotationKind::kTrunk;
  s.tree_id = tree_id;
  s.shape_type = "polygon";
  s.points = {{10, 5}, {20, 5}, {20, 15}, {10, 15}};
  f.shapes.push_back(s);
  return f;
}

// ROW with 3 front and 2 back frames, front/000001 annotated.
void MakeRow(const std::string& row) {
  fs::create_directories(row);
  WriteRig(row + "/rig.json", TinyRig());
  for (const std::string side : {"front", "back"}) {
    for (const char* sub : {"color", "depth", "annotations"}) {
      fs::create_directories(row + "/" + side + "/" + sub);
    }
    const int n = side == "front" ? 3 : 2;
    for (int i = 0; i < n; ++i) {
      const std::string stem = "00000" + std::to_string(i);
      WriteColorImage(row + "/" + side + "/color/" + stem + ".png", Colour());
      WriteDepthPng(row + "/" + side + "/depth/" + stem + ".png",
                    DepthMetres(1.0 + 0.1 * i), 0.001);
    }
  }
  WriteLabelMe(row + "/front/annotations/000001.json", TrunkAnnotation("T-1"));
}

TEST(RowDataset, LoadsTinyRow) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  const RowDataset ds = RowDataset::Load(row);
  EXPECT_EQ(ds.rig().color.width, kW);
  ASSERT_EQ(ds.frames(Side::kFront).size(), 3u);
  ASSERT_EQ(ds.frames(Side::kBack).size(), 2u);
  const Frame& f1 = ds.frames(Side::kFront)[1];
  EXPECT_EQ(f1.stem, "000001");
  EXPECT_TRUE(fs::path(f1.color_path).is_absolute());
  EXPECT_EQ(fs::path(f1.depth_path).filename(), "000001.png");
  EXPECT_EQ(fs::path(f1.annotation_path).filename(), "000001.json");
  EXPECT_TRUE(ds.frames(Side::kFront)[0].annotation_path.empty());
  EXPECT_FALSE(ds.ground_truth().has_value());
  EXPECT_EQ(fs::path(ds.SideDir(Side::kBack)).filename(), "back");

  const cv::Mat c = ds.ReadColor(f1);
  EXPECT_EQ(c.type(), CV_8UC3);
  EXPECT_EQ(c.at<cv::Vec3b>(3, 4), cv::Vec3b(40, 120, 200));
  const cv::Mat d = ds.ReadDepthMetres(f1);
  EXPECT_EQ(d.type(), CV_32F);
  EXPECT_NEAR(d.at<float>(5, 5), 1.1, 1e-6);
  const auto a = ds.ReadAnnotation(f1);
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->shapes.at(0).tree_id, "T-1");
  EXPECT_FALSE(ds.ReadAnnotation(ds.frames(Side::kFront)[0]).has_value());
}

TEST(RowDataset, FramesSortedByNameAndJpegAccepted) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  WriteColorImage(row + "/back/color/000010.jpg", Colour());
  WriteDepthPng(row + "/back/depth/000010.png", DepthMetres(2.0), 0.001);
  // Plain name order (not numeric): 000000 < 0000005 < 000001 < 000010.
  WriteColorImage(row + "/back/color/0000005.png", Colour());
  WriteDepthPng(row + "/back/depth/0000005.png", DepthMetres(2.0), 0.001);
  const RowDataset ds = RowDataset::Load(row);
  const auto& back = ds.frames(Side::kBack);
  ASSERT_EQ(back.size(), 4u);
  EXPECT_EQ(back[0].stem, "000000");
  EXPECT_EQ(back[1].stem, "0000005");
  EXPECT_EQ(back[2].stem, "000001");
  EXPECT_EQ(back[3].stem, "000010");
  EXPECT_EQ(ds.ReadColor(back[3]).size(), cv::Size(kW, kH));
}

TEST(RowDataset, GroundTruthLoadedAndChecked) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  GroundTruth gt;
  GroundTruthTree tree;
  tree.id = "T-1";
  tree.height_m = 2.0;
  gt.trees.push_back(tree);
  GroundTruthCamera cam;
  cam.frame = "000002";
  gt.cameras["front"].push_back(cam);
  WriteGroundTruth(row + "/ground_truth.json", gt);
  const RowDataset ds = RowDataset::Load(row);
  ASSERT_TRUE(ds.ground_truth().has_value());
  EXPECT_EQ(*ds.ground_truth()->FindTree("T-1")->height_m, 2.0);

  gt.cameras["back"].push_back(cam);  // back has only 000000, 000001
  WriteGroundTruth(row + "/ground_truth.json", gt);
  ExpectInputError([&] { RowDataset::Load(row); },
                   {"ground_truth.json", "cameras.back", "000002"});

  WriteStringAtomically(row + "/ground_truth.json", "{\"trees\": [}");
  ExpectInputError([&] { RowDataset::Load(row); },
                   {"ground_truth.json", "malformed JSON"});
}

TEST(RowDataset, MissingDepthFrame) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  fs::remove(row + "/back/depth/000001.png");
  ExpectInputError([&] { RowDataset::Load(row); },
                   {"back/color/000001.png", "has no depth frame"});
  RowLoadOptions options;
  options.allow_missing_depth = true;
  const RowDataset ds = RowDataset::Load(row, options);
  const Frame& f = ds.frames(Side::kBack)[1];
  EXPECT_TRUE(f.depth_path.empty());
  ExpectInputError([&] { ds.ReadDepthMetres(f); },
                   {"back/color/000001.png", "has no depth frame"});
  // Even without any depth folder.
  fs::remove_all(row + "/back/depth");
  EXPECT_EQ(RowDataset::Load(row, options).frames(Side::kBack).size(), 2u);
  ExpectInputError([&] { RowDataset::Load(row); },
                   {"back/color/000000.png", "has no depth frame"});
}

TEST(RowDataset, DepthWithoutColour) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  WriteDepthPng(row + "/front/depth/000007.png", DepthMetres(1.0), 0.001);
  ExpectInputError([&] { RowDataset::Load(row); },
                   {"front/depth/000007.png", "no colour frame"});
}

TEST(RowDataset, DepthOfAnotherSize) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  const std::string depth = row + "/front/depth/000002.png";
  WriteDepthPng(depth, DepthMetres(1.0, kW + 2, kH), 0.001);
  ExpectInputError([&] { RowDataset::Load(row); }, {depth, "34x24", "32x24"});
  ExpectInputError([&] { ReadDepthPng(depth, 0.001, cv::Size(kW, kH)); },
                   {depth, "34x24", "32x24"});
}

TEST(RowDataset, DepthNotSixteenBit) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  const std::string depth = row + "/back/depth/000000.png";
  cv::imwrite(depth, cv::Mat(kH, kW, CV_8UC1, cv::Scalar(7)));
  ExpectInputError([&] { RowDataset::Load(row); },
                   {depth, "16-bit single-channel", "8-bit"});
  ExpectInputError([&] { ReadDepthPng(depth, 0.001); }, {depth, "8-bit"});
  cv::imwrite(depth, cv::Mat(kH, kW, CV_16UC3, cv::Scalar(7, 7, 7)));
  ExpectInputError([&] { RowDataset::Load(row); }, {depth, "3 channel"});
  ExpectInputError([&] { ReadDepthPng(depth, 0.001); }, {depth, "3 channel"});
  WriteStringAtomically(depth, "not a png at all");
  ExpectInputError([&] { RowDataset::Load(row); }, {depth, "not a PNG"});
  ExpectInputError([&] { ReadDepthPng(row + "/nothing.png", 0.001); },
                   {"nothing.png", "does not exist"});
}

TEST(RowDataset, ColourOfAnotherSizeThanRig) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  const std::string color = row + "/front/color/000000.png";
  WriteColorImage(color, Colour(kW, kH + 1));
  ExpectInputError([&] { RowDataset::Load(row); },
                   {color, "32x25", "rig.json says 32x24"});
  ExpectInputError([&] { ReadColorImage(color, cv::Size(kW, kH)); },
                   {color, "32x25"});
}

TEST(RowDataset, ColourGreyAndAlphaConvertedToBgr) {
  test::TempDir dir;
  cv::imwrite(dir / "g.png", cv::Mat(kH, kW, CV_8UC1, cv::Scalar(9)));
  const cv::Mat g = ReadColorImage(dir / "g.png");
  EXPECT_EQ(g.type(), CV_8UC3);
  EXPECT_EQ(g.at<cv::Vec3b>(0, 0), cv::Vec3b(9, 9, 9));
  cv::imwrite(dir / "a.png", cv::Mat(kH, kW, CV_8UC4, cv::Scalar(1, 2, 3, 4)));
  const cv::Mat a = ReadColorImage(dir / "a.png");
  EXPECT_EQ(a.type(), CV_8UC3);
  EXPECT_EQ(a.at<cv::Vec3b>(0, 0), cv::Vec3b(1, 2, 3));
  cv::imwrite(dir / "s.png", cv::Mat(kH, kW, CV_16UC3, cv::Scalar(1, 2, 3)));
  ExpectInputError([&] { ReadColorImage(dir / "s.png"); }, {"s.png", "8-bit"});
  const ImageHeader h = ReadImageHeader(dir / "a.png");
  EXPECT_TRUE(h.is_png);
  EXPECT_EQ(h.channels, 4);
  EXPECT_EQ(h.size, cv::Size(kW, kH));
  WriteColorImage(dir / "c.jpeg", Colour(40, 30));
  const ImageHeader j = ReadImageHeader(dir / "c.jpeg");
  EXPECT_FALSE(j.is_png);
  EXPECT_EQ(j.size, cv::Size(40, 30));
  EXPECT_EQ(j.bit_depth, 8);
  EXPECT_EQ(j.channels, 3);
}

TEST(RowDataset, RigProblemsNameRigJson) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  WriteStringAtomically(row + "/rig.json", "{\"color\": ");
  ExpectInputError([&] { RowDataset::Load(row); },
                   {row + "/rig.json", "malformed JSON"});
  Rig rig = TinyRig();
  WriteStringAtomically(row + "/rig.json",
                        "{\"color\": {\"model\": \"PINHOLE\", \"width\": 32, "
                        "\"height\": 24, \"params\": [-30, 30, 15.5, 11.5]}}");
  ExpectInputError([&] { RowDataset::Load(row); },
                   {row + "/rig.json", "focal length"});
  fs::remove(row + "/rig.json");
  ExpectInputError([&] { RowDataset::Load(row); },
                   {row + "/rig.json", "does not exist"});
}

TEST(RowDataset, MissingSideOrColourFolder) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  fs::remove_all(row + "/back/color");
  ExpectInputError([&] { RowDataset::Load(row); },
                   {"back/color", "does not exist"});
  fs::remove_all(row + "/back");
  ExpectInputError([&] { RowDataset::Load(row); }, {"back", "does not exist"});
  ExpectInputError([&] { RowDataset::Load(dir / "nope"); },
                   {"nope", "does not exist"});
}

TEST(RowDataset, BadAnnotations) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  const std::string ann = row + "/front/annotations/000001.json";
  WriteStringAtomically(ann, "{\"shapes\": [");
  ExpectInputError([&] { RowDataset::Load(row); }, {ann, "malformed JSON"});

  LabelMeFile f = TrunkAnnotation("T-1");
  f.shapes[0].points.resize(2);
  WriteStringAtomically(ann, LabelMeToJson(f));
  ExpectInputError([&] { RowDataset::Load(row); },
                   {ann, "shape 0", "trunk:T-1", "at least 3 points"});

  f = TrunkAnnotation("T-1");
  f.shapes[0].points[2] = Eigen::Vector2d(kW - 0.4, 3);
  WriteStringAtomically(ann, LabelMeToJson(f));
  ExpectInputError([&] { RowDataset::Load(row); },
                   {ann, "shape 0", "point 2", "outside"});

  f = TrunkAnnotation("T-1");
  f.image_width = 64;
  WriteLabelMe(ann, f);
  ExpectInputError([&] { RowDataset::Load(row); }, {ann, "64x24", "32x24"});

  fs::remove(ann);
  WriteLabelMe(row + "/back/annotations/000099.json", TrunkAnnotation("T-1"));
  ExpectInputError([&] { RowDataset::Load(row); },
                   {"back/annotations/000099.json", "no colour frame"});
}

TEST(RowDataset, UnexpectedFilesAreNamed) {
  test::TempDir dir;
  const std::string row = dir / "row";
  MakeRow(row);
  WriteStringAtomically(row + "/front/color/notes.txt", "x");
  ExpectInputError([&] { RowDataset::Load(row); },
                   {"front/color/notes.txt", "not a colour frame"});
  fs::remove(row + "/front/color/notes.txt");
  WriteColorImage(row + "/front/color/000001.jpg", Colour());
  ExpectInputError([&] { RowDataset::Load(row); },
                   {"000001", "two colour frame"});
  fs::remove(row + "/front/color/000001.jpg");
  WriteStringAtomically(row + "/front/color/.DS_Store", "x");  // ignored
  EXPECT_EQ(RowDataset::Load(row).frames(Side::kFront).size(), 3u);
}

TEST(DepthPng, QuantisationRoundTrip) {
  test::TempDir dir;
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> uniform(0.1, 10.0);
  for (const double scale : {0.001, 0.00025, 0.01}) {
    cv::Mat depth(40, 50, CV_64F);
    for (int r = 0; r < depth.rows; ++r) {
      for (int c = 0; c < depth.cols; ++c)
        depth.at<double>(r, c) = uniform(rng);
    }
    // Invalid values become 0.
    depth.at<double>(0, 0) = 0.0;
    depth.at<double>(0, 1) = -1.0;
    depth.at<double>(0, 2) = std::numeric_limits<double>::quiet_NaN();
    depth.at<double>(0, 3) = std::numeric_limits<double>::infinity();
    depth.at<double>(0, 4) = 65535.6 * scale;  // beyond the 16-bit range
    depth.at<double>(0, 5) = 65535.4 * scale;  // rounds to 65535
    depth.at<double>(0, 6) = 0.4 * scale;      // rounds to 0
    const std::string path = dir / "d.png";
    WriteDepthPng(path, depth, scale);
    const ImageHeader h = ReadImageHeader(path);
    EXPECT_EQ(h.bit_depth, 16);
    EXPECT_EQ(h.channels, 1);
    const cv::Mat back = ReadDepthPng(path, scale, cv::Size(50, 40));
    for (int c = 0; c <= 4; ++c) EXPECT_EQ(back.at<float>(0, c), 0.f) << c;
    EXPECT_NEAR(back.at<float>(0, 5), 65535 * scale, 1e-6 * 65535 * scale);
    EXPECT_EQ(back.at<float>(0, 6), 0.f);
    double max_err = 0;
    for (int r = 1; r < depth.rows; ++r) {
      for (int c = 0; c < depth.cols; ++c) {
        const double z = depth.at<double>(r, c);
        if (z / scale > 65535) continue;
        max_err = std::max(max_err, std::abs(back.at<float>(r, c) - z));
      }
    }
    // Half a quantisation step plus float32 rounding.
    EXPECT_LE(max_err, scale / 2 + 1e-6) << scale;
    EXPECT_GT(max_err, scale / 4) << "quantisation not exercised";
  }
  // Float input, too.
  const cv::Mat f = DepthMetres(1.23456);
  WriteDepthPng(dir / "f.png", f, 0.001);
  EXPECT_NEAR(ReadDepthPng(dir / "f.png", 0.001).at<float>(0, 0), 1.235, 1e-6);
  EXPECT_THROW(WriteDepthPng(dir / "f.png", f, 0.0), std::invalid_argument);
  EXPECT_THROW(WriteDepthPng(dir / "f.png", Colour(), 0.001),
               std::invalid_argument);
}

void ExpectProjectionRoundTrip(const CameraIntrinsics& camera) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-0.5, camera.width - 0.5);
  std::uniform_real_distribution<double> v(-0.5, camera.height - 0.5);
  std::uniform_real_distribution<double> z(0.3, 5.0);
  const Rigid3d world_from_camera(
      Eigen::Quaterniond(
          Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized())),
      Eigen::Vector3d(1.0, -2.0, 0.5));
  double max_err = 0;
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector2d uv(u(rng), v(rng));
    const double depth = z(rng);
    const Eigen::Vector3d x_cam = BackProjectDepthPixel(camera, uv, depth);
    EXPECT_NEAR(x_cam.z(), depth, 1e-15);
    Eigen::Vector2d back;
    ASSERT_TRUE(ProjectWorldPoint(camera, world_from_camera,
                                  world_from_camera * x_cam, &back));
    max_err = std::max(max_err, (back - uv).norm());
  }
  EXPECT_LT(max_err, 1e-9);
}

TEST(Projection, BackProjectProjectRoundTripPinhole) {
  CameraIntrinsics cam;
  cam.model = CameraModelId::kPinhole;
  cam.width = 640;
  cam.height = 480;
  cam.params = {615.0, 612.0, 319.5, 239.5};
  ExpectProjectionRoundTrip(cam);
  // Known answer: principal point at depth 2 -> (0, 0, 2); pixel (619.5,
  // 239.5) -> x = 300 / 615 * 2.
  EXPECT_TRUE(BackProjectDepthPixel(cam, {319.5, 239.5}, 2.0)
                  .isApprox(Eigen::Vector3d(0, 0, 2), 1e-15));
  EXPECT_NEAR(BackProjectDepthPixel(cam, {619.5, 239.5}, 2.0).x(),
              600.0 / 615.0, 1e-15);
}

TEST(Projection, BackProjectProjectRoundTripOpenCvDistortion) {
  CameraIntrinsics cam;
  cam.model = CameraModelId::kOpenCv;
  cam.width = 640;
  cam.height = 480;
  cam.params = {615.0, 612.0, 322.0, 236.0, -0.05, 0.01, 0.001, -0.0005};
  ExpectProjectionRoundTrip(cam);
  // The distortion matters: a pinhole back-projection of a corner pixel is
  // off by pixels.
  CameraIntrinsics pinhole = cam;
  pinhole.model = CameraModelId::kPinhole;
  pinhole.params.resize(4);
  const Eigen::Vector3d x = BackProjectDepthPixel(pinhole, {0, 0}, 1.0);
  Eigen::Vector2d uv;
  cam.ImageFromCamera(x, &uv);
  EXPECT_GT(uv.norm(), 1.0);
}

TEST(Projection, BehindOrOutsideIsFalse) {
  CameraIntrinsics cam;
  cam.model = CameraModelId::kPinhole;
  cam.width = 64;
  cam.height = 48;
  cam.params = {50, 50, 31.5, 23.5};
  const Rigid3d identity;
  Eigen::Vector2d uv(-7, -7);
  EXPECT_FALSE(ProjectWorldPoint(cam, identity, {0, 0, -1}, &uv));
  EXPECT_FALSE(ProjectWorldPoint(cam, identity, {0, 0, 0}, &uv));
  EXPECT_EQ(uv, Eigen::Vector2d(-7, -7));
  // u = 31.5 + 50 * x / z: the border u = 63.5 is x = 0.64 at z = 1.
  EXPECT_TRUE(ProjectWorldPoint(cam, identity, {0.6399, 0, 1}, &uv));
  EXPECT_FALSE(ProjectWorldPoint(cam, identity, {0.6401, 0, 1}, &uv));
  EXPECT_TRUE(ProjectWorldPoint(cam, identity, {-0.6399, -0.4799, 1}, &uv));
  EXPECT_FALSE(ProjectWorldPoint(cam, identity, {0, -0.4801, 1}, &uv));
  // A camera 2 m behind the origin looking along +z sees the origin centred.
  const Rigid3d world_from_camera(Eigen::Quaterniond::Identity(),
                                  Eigen::Vector3d(0, 0, -2));
  ASSERT_TRUE(ProjectWorldPoint(cam, world_from_camera, {0, 0, 0}, &uv));
  EXPECT_TRUE(uv.isApprox(Eigen::Vector2d(31.5, 23.5), 1e-15));
}

TEST(Side, Names) {
  EXPECT_STREQ(SideName(Side::kFront), "front");
  EXPECT_STREQ(SideName(Side::kBack), "back");
  EXPECT_EQ(ParseSide("back"), Side::kBack);
  EXPECT_THROW(ParseSide("left"), std::invalid_argument);
}

}  // namespace
}  // namespace treemorph

namespace treemorph {
namespace {

// Fuzzing finding (fuzz/corpus/color_png/regress_*): a 200-byte PNG whose
// header declares 30000 x 30000 RGBA made OpenCV allocate 3.6 GB before
// failing; the header is now checked first (at most 2^26 pixels).
TEST(RowDataset, FuzzRegressionImageBombsAreRefusedBeforeDecoding) {
  const auto inputs = test::FuzzRegressionInputs("color_png");
  ASSERT_GE(inputs.size(), 1u);
  for (const std::string& path : inputs) {
    SCOPED_TRACE(path);
    test::ExpectInputErrorAt(path, [&] { ReadColorImage(path); },
                             {"pixels"});
    test::ExpectInputErrorAt(path, [&] { ReadDepthPng(path, 0.001); },
                             {"pixels"});
  }
}

}  // namespace
}  // namespace treemorph
