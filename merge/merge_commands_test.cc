// End-to-end test of `treemorph align_sides` and `treemorph semantic_ba` on
// a small synthetic two-sided row written to disk (rig, colour and depth
// frames, metric models, semantics.json). Needs the built `treemorph`
// binary (skipped when it has not been built yet) and, for the last check,
// stock colmap.

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/rig.h"
#include "colmap_ext/row_dataset.h"
#include "merge/drift.h"
#include "merge/synthetic_two_sided.h"
#include "semantic/semantic_objects.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

namespace fs = std::filesystem;
using test::RunCommand;
using test::ShellQuote;

// Writes ROW (rig, blank colour frames, depth frames holding the measured
// depth around every keypoint) and WS (metric models and semantics).
void WriteScene(const SyntheticTwoSidedScene& s, const std::string& row,
                const std::string& ws) {
  fs::create_directories(row);
  WriteRig(row + "/rig.json", s.rig);
  for (int side = 0; side < 2; ++side) {
    const std::string name = side == 0 ? "front" : "back";
    const Reconstruction& rec = side == 0 ? s.front : s.back;
    const auto& depth = side == 0 ? s.front_depth : s.back_depth;
    fs::create_directories(row + "/" + name + "/color");
    fs::create_directories(row + "/" + name + "/depth");
    std::vector<cv::Mat> maps(rec.images.size());
    for (auto& m : maps) m = cv::Mat::zeros(480, 640, CV_32F);
    for (const auto& d : depth) {
      const int u = static_cast<int>(std::lround(d.uv_opencv.x()));
      const int v = static_cast<int>(std::lround(d.uv_opencv.y()));
      for (int dv = -1; dv <= 1; ++dv) {
        for (int du = -1; du <= 1; ++du) {
          if (u + du < 0 || u + du >= 640 || v + dv < 0 || v + dv >= 480)
            continue;
          maps[d.image_index].at<float>(v + dv, u + du) =
              static_cast<float>(d.depth_m);
        }
      }
    }
    for (size_t i = 0; i < rec.images.size(); ++i) {
      const std::string stem = fs::path(rec.images[i].name).stem().string();
      WriteColorImage(row + "/" + name + "/color/" + stem + ".png",
                      cv::Mat(480, 640, CV_8UC3, cv::Scalar(90, 120, 100)));
      WriteDepthPng(row + "/" + name + "/depth/" + stem + ".png", maps[i],
                    s.rig.depth_scale);
    }
    fs::create_directories(ws + "/" + name);
    WriteBinaryModel(ws + "/" + name + "/metric", rec);
    WriteSideSemantics(ws + "/" + name + "/semantics.json",
                       side == 0 ? s.front_semantics : s.back_semantics);
  }
}

class MergeCommands : public ::testing::Test {
 protected:
  void SetUp() override {
    // TREEMORPH_EXECUTABLE overrides the binary under test.
    const char* env = std::getenv("TREEMORPH_EXECUTABLE");
    exe_ = env ? env : test::TreemorphExecutable();
    if (!fs::exists(exe_))
      GTEST_SKIP() << "treemorph binary not built: " << exe_;
    SyntheticTwoSidedOptions o;
    o.num_trees = 4;
    o.feature_points_per_tree = 45;
    o.semantic_points_per_frame = 20;
    o.seed = 8;
    scene_ = MakeSyntheticTwoSidedScene(o);
    DriftOptions d;
    d.yaw_deg_per_10m = 4.0;
    d.walk_sigma_m_per_sqrt_m = 0.003;
    InjectDrift(d, &scene_.back, &scene_.back_semantics);
    row_ = dir_ / "row";
    ws_ = dir_ / "ws";
    WriteScene(scene_, row_, ws_);
  }

  test::CommandResult AlignSides(const std::string& front,
                                 const std::string& back) {
    return RunCommand(ShellQuote(exe_) + " align_sides --front_semantics " +
                      ShellQuote(front) + " --back_semantics " +
                      ShellQuote(back) + " --output " +
                      ShellQuote(ws_ + "/initial_transform.json"));
  }

  std::string exe_;
  test::TempDir dir_;
  std::string row_, ws_;
  SyntheticTwoSidedScene scene_;
};

TEST_F(MergeCommands, AlignSidesThenSemanticBaWriteAMergedModelAndAlignment) {
  const auto a =
      AlignSides(ws_ + "/front/semantics.json", ws_ + "/back/semantics.json");
  ASSERT_EQ(a.exit_code, 0) << a.output;
  const auto init =
      nlohmann::json::parse(ReadFileToString(ws_ + "/initial_transform.json"));
  EXPECT_EQ(init["status"], "ok");
  EXPECT_EQ(init["residuals"].size(), 8u);  // 4 trunks + 4 grounds

  const auto b = RunCommand(ShellQuote(exe_) + " semantic_ba --row_path " +
                            ShellQuote(row_) + " --workspace " +
                            ShellQuote(ws_) + " --max_num_iterations 30");
  ASSERT_EQ(b.exit_code, 0) << b.output;
  EXPECT_NE(b.output.find("semantic_ba: iteration 1 "), std::string::npos)
      << b.output;
  const Reconstruction merged = ReadModel(ws_ + "/merged");
  EXPECT_EQ(merged.images.size(),
            scene_.front.images.size() + scene_.back.images.size());
  EXPECT_EQ(merged.images.front().name, "front/000000.png");
  EXPECT_TRUE(fs::exists(ws_ + "/merged/front_semantics.json"));
  const auto al =
      nlohmann::json::parse(ReadFileToString(ws_ + "/alignment.json"));
  ASSERT_EQ(al["trees"].size(), 4u);
  const double before = al["summary"]["initial"]["mean_m"].get<double>();
  const double after = al["summary"]["semantic_ba"]["mean_m"].get<double>();
  EXPECT_LT(after, before) << b.output;
  EXPECT_LT(after, 0.005) << b.output;
  EXPECT_GE(al["iteration_costs"].size(), 2u);

  const std::string colmap = test::ColmapExecutable();
  if (colmap.empty()) GTEST_SKIP() << "no colmap binary";
  const auto c = RunCommand(ShellQuote(colmap) + " model_analyzer --path " +
                            ShellQuote(ws_ + "/merged"));
  ASSERT_EQ(c.exit_code, 0) << c.output;
  EXPECT_NE(c.output.find("Registered images: " +
                          std::to_string(merged.images.size())),
            std::string::npos)
      << c.output;
}

TEST_F(MergeCommands, BadInputsAreRejectedNamingTheFile) {
  // Malformed semantics.
  const std::string bad = ws_ + "/bad.json";
  std::ofstream(bad) << "{\"side\": \"back\", \"trunks\": [";
  auto r = AlignSides(ws_ + "/front/semantics.json", bad);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find(bad), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("malformed JSON"), std::string::npos) << r.output;
  // The sides swapped.
  r = AlignSides(ws_ + "/back/semantics.json", ws_ + "/front/semantics.json");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("expected \"front\""), std::string::npos) << r.output;
  // Too few shared trees: a clear error and a JSON with the status.
  SideSemantics few = scene_.back_semantics;
  few.trunks.resize(1);
  WriteSideSemantics(ws_ + "/few.json", few);
  r = AlignSides(ws_ + "/front/semantics.json", ws_ + "/few.json");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("at least two trunks"), std::string::npos)
      << r.output;
  // semantic_ba refuses a failed initial transformation ...
  const std::string sba = ShellQuote(exe_) + " semantic_ba --row_path " +
                          ShellQuote(row_) + " --workspace " + ShellQuote(ws_);
  r = RunCommand(sba);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("initial_transform.json"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("insufficient"), std::string::npos) << r.output;
  // ... and a missing side.
  ASSERT_EQ(
      AlignSides(ws_ + "/front/semantics.json", ws_ + "/back/semantics.json")
          .exit_code,
      0);
  fs::remove(ws_ + "/back/semantics.json");
  r = RunCommand(sba);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find(ws_ + "/back/semantics.json"), std::string::npos)
      << r.output;
  fs::remove_all(ws_ + "/back/metric");
  r = RunCommand(sba);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("back/metric"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(ws_ + "/merged"));
}

}  // namespace
}  // namespace treemorph
