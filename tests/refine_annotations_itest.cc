// End-to-end checks of refine_depth, propagate_annotations,
// import_annotations and export_annotations on a small synthetic row (a
// trunk in front of a plane, flying pixels at its silhouettes, exact poses).

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgproc.hpp>
#include <random>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/database.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/pixel_convention.h"
#include "colmap_ext/rig.h"
#include "colmap_ext/row_dataset.h"
#include "tests/synthetic_depth.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {
namespace fs = std::filesystem;

constexpr int kNumFrames = 8;

std::string Stem(int i) {
  char buf[16];
  std::snprintf(buf, sizeof(buf), "%06d", i);
  return buf;
}

struct SyntheticRow {
  std::string row, model;
  CameraIntrinsics camera = test::TestCamera(320, 240);
  int num_flying_frame3 = 0;
  cv::Mat flying3;
};

SyntheticRow MakeRow(const test::TempDir& dir) {
  SyntheticRow r;
  r.row = dir / "row";
  r.model = dir / "metric";
  Rig rig;
  rig.color = r.camera;
  rig.ir = r.camera;
  rig.depth_scale = 0.001;
  rig.stereo_baseline_m = 0.05;
  fs::create_directories(r.row);
  WriteRig(r.row + "/rig.json", rig);
  test::AnalyticScene scene;
  scene.planes.push_back(
      {Eigen::Vector3d(0, 0, 2.2), Eigen::Vector3d(0, 0, -1)});
  scene.cylinders.push_back(
      {Eigen::Vector3d(0, 0, 1.0), Eigen::Vector3d::UnitY(), 0.05});
  Reconstruction model;
  ModelCamera mc;
  mc.camera_id = 1;
  mc.model_id = static_cast<int>(CameraModelId::kPinhole);
  mc.width = r.camera.width;
  mc.height = r.camera.height;
  mc.params = CameraParamsColmapFromOpenCv(r.camera.model, r.camera.params);
  model.cameras.push_back(mc);
  std::mt19937 rng(5);
  for (int i = 0; i < kNumFrames; ++i) {
    const Rigid3d world_from_camera =
        test::CameraAt(Eigen::Vector3d(-0.08 + 0.02 * i, 0, 0));
    cv::Mat depth;
    scene.Render(r.camera, world_from_camera, &depth);
    const cv::Mat flying = test::AddFlyingPixels(0.3, &rng, &depth);
    if (i == 3) {
      r.flying3 = flying;
      r.num_flying_frame3 = cv::countNonZero(flying);
    }
    cv::Mat gray;
    depth.convertTo(gray, CV_8U, 100);
    cv::Mat color;
    cv::cvtColor(gray, color, cv::COLOR_GRAY2BGR);
    for (const char* side : {"front", "back"}) {
      const std::string s = r.row + "/" + side;
      fs::create_directories(s + "/color");
      fs::create_directories(s + "/depth");
      WriteColorImage(s + "/color/" + Stem(i) + ".png", color);
      WriteDepthPng(s + "/depth/" + Stem(i) + ".png", depth, rig.depth_scale);
    }
    ModelImage image;
    image.image_id = i + 1;
    image.camera_id = 1;
    image.name = Stem(i) + ".png";
    image.cam_from_world = world_from_camera.Inverse();
    model.images.push_back(image);
  }
  model.Reindex();
  WriteBinaryModel(r.model, model);
  // Trunk polygon in frame 0: trunk centre at u = cx + f * 0.08.
  const double uc = r.camera.PrincipalX() + r.camera.FocalX() * 0.08;
  fs::create_directories(r.row + "/front/annotations");
  std::ofstream(r.row + "/front/annotations/000000.json")
      << "{\"shapes\": [{\"label\": \"trunk:T-01\", \"points\": [[" << uc - 10
      << ", 100], [" << uc + 10 << ", 100], [" << uc + 10 << ", 140], ["
      << uc - 10
      << ", 140]], \"shape_type\": \"polygon\"}], \"imagePath\": "
         "\"../color/000000.png\", \"imageWidth\": 320, \"imageHeight\": 240}";
  return r;
}

std::string RunTreemorph(const std::string& args, int* code) {
  const test::CommandResult r =
      test::RunCommand(test::TreemorphExecutable() + " " + args);
  *code = r.exit_code;
  return r.output;
}

TEST(RefineDepthCommand, WritesRefinedFramesAndRefusesTheRawFolder) {
  test::TempDir dir;
  const SyntheticRow r = MakeRow(dir);
  const std::string raw3 = ReadFileToString(r.row + "/front/depth/000003.png");
  int code = 0;
  std::string out = RunTreemorph(
      "refine_depth --row_path " + test::ShellQuote(r.row) +
          " --side front --input_path " + test::ShellQuote(r.model) +
          " --output_path " + test::ShellQuote(r.row + "/front/depth/"),
      &code);
  EXPECT_NE(code, 0) << out;
  EXPECT_NE(out.find("refusing"), std::string::npos) << out;

  const std::string refined = dir / "ws/front/depth_refined";
  out = RunTreemorph("refine_depth --row_path " + test::ShellQuote(r.row) +
                         " --side front --input_path " +
                         test::ShellQuote(r.model) + " --output_path " +
                         test::ShellQuote(refined),
                     &code);
  ASSERT_EQ(code, 0) << out;
  EXPECT_NE(out.find("Removed (fused depth inconsistent):"), std::string::npos)
      << out;
  EXPECT_NE(out.find("Removed (floating):"), std::string::npos) << out;
  for (int i = 0; i < kNumFrames; ++i) {
    EXPECT_TRUE(fs::exists(refined + "/" + Stem(i) + ".png")) << i;
  }
  // The raw depth is untouched.
  EXPECT_EQ(ReadFileToString(r.row + "/front/depth/000003.png"), raw3);
  // Flying pixels of frame 3 are gone.
  const cv::Mat d = ReadDepthPng(refined + "/000003.png", 0.001);
  const int kept = cv::countNonZero(r.flying3 & (d > 0));
  std::printf("frame 3: %d of %d flying pixels kept\n", kept,
              r.num_flying_frame3);
  EXPECT_LT(kept, 0.1 * r.num_flying_frame3);
}

TEST(AnnotationCommands, PropagateImportExport) {
  test::TempDir dir;
  const SyntheticRow r = MakeRow(dir);
  int code = 0;
  const std::string prop = dir / "proposals";
  std::string out = RunTreemorph(
      "propagate_annotations --row_path " + test::ShellQuote(r.row) +
          " --side front --input_path " + test::ShellQuote(r.model) +
          " --output_path " + test::ShellQuote(prop) + " --num_following 3",
      &code);
  ASSERT_EQ(code, 0) << out;
  EXPECT_NE(out.find("Proposals: 3 in 3 frames"), std::string::npos) << out;
  EXPECT_NE(out.find("Flagged for re-annotation: 0"), std::string::npos) << out;
  for (int i = 1; i <= 3; ++i) {
    const LabelMeFile f =
        ReadLabelMe(prop + "/annotations/" + Stem(i) + ".json");
    ASSERT_EQ(f.shapes.size(), 1u);
    EXPECT_TRUE(f.shapes[0].is_proposal);
    EXPECT_EQ(f.shapes[0].tree_id, "T-01");
    EXPECT_TRUE(fs::exists(prop + "/overlays/" + Stem(i) + ".png"));
  }
  EXPECT_FALSE(fs::exists(prop + "/annotations/000004.json"));
  EXPECT_TRUE(fs::exists(prop + "/proposals.csv"));

  // Database with the side's images; import user annotation + proposals.
  const std::string db_path = dir / "database.db";
  {
    Database db(db_path, DatabaseMode::kCreate);
    DatabaseCamera c;
    c.model_id = 1;
    c.width = 320;
    c.height = 240;
    c.params = {307.5, 307.5, 160, 120};
    const camera_t cid = db.WriteCamera(c);
    for (int i = 0; i < kNumFrames; ++i) {
      DatabaseImage im;
      im.name = Stem(i) + ".png";
      im.camera_id = cid;
      db.WriteImage(im);
    }
  }
  for (int round = 0; round < 2; ++round) {
    out = RunTreemorph("import_annotations --database_path " +
                           test::ShellQuote(db_path) + " --annotations " +
                           test::ShellQuote(r.row + "/front/annotations"),
                       &code);
    ASSERT_EQ(code, 0) << out;
    out = RunTreemorph("import_annotations --database_path " +
                           test::ShellQuote(db_path) + " --annotations " +
                           test::ShellQuote(prop + "/annotations"),
                       &code);
    ASSERT_EQ(code, 0) << out;
    EXPECT_NE(out.find("Database now holds: 4 trunk, 0 ground"),
              std::string::npos)
        << out;
  }
  const std::string exported = dir / "exported";
  out = RunTreemorph("export_annotations --database_path " +
                         test::ShellQuote(db_path) + " --output_path " +
                         test::ShellQuote(exported),
                     &code);
  ASSERT_EQ(code, 0) << out;
  EXPECT_NE(out.find("LabelMe files written: 4"), std::string::npos) << out;
  EXPECT_FALSE(ReadLabelMe(exported + "/000000.json").shapes[0].is_proposal);
  EXPECT_TRUE(ReadLabelMe(exported + "/000002.json").shapes[0].is_proposal);

  // Unknown image: one error line naming the file and the shape.
  fs::create_directories(dir / "bad");
  std::ofstream(dir / "bad/000099.json")
      << "{\"shapes\": [{\"label\": \"trunk:T-01\", \"points\": [[1, 1], [9, "
         "1], [9, 9]]}], \"imagePath\": \"000099.png\", \"imageWidth\": 320, "
         "\"imageHeight\": 240}";
  out = RunTreemorph("import_annotations --database_path " +
                         test::ShellQuote(db_path) + " --annotations " +
                         test::ShellQuote(dir / "bad"),
                     &code);
  EXPECT_EQ(code, 1) << out;
  EXPECT_NE(out.find("000099.json"), std::string::npos) << out;
  EXPECT_NE(out.find("shape 0"), std::string::npos) << out;
}

}  // namespace
}  // namespace treemorph
