// Bad input of the single-side chain (scripts/reconstruct_side.sh: stock
// COLMAP SfM + treemorph depth_ba): too few frames, an unknown side, a
// missing row.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "colmap_ext/rig.h"
#include "colmap_ext/row_dataset.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

namespace fs = std::filesystem;
using test::RunCommand;
using test::ShellQuote;

// The metric chain itself (ATE and scale error of both sides against the
// ground truth) is asserted in run_row_itest.cc, which reconstructs the tiny
// row once; here only the bad inputs of the single-side script.
class SingleSide : public ::testing::Test {
 protected:
  void SetUp() override {
    if (test::ColmapExecutable().empty()) GTEST_SKIP() << "colmap not found";
    dir_ = std::make_unique<test::TempDir>("treemorph_single_side");
    row_ = dir_->path() + "/row";
    const auto synth = RunCommand(ShellQuote(test::TreemorphExecutable()) +
                                  " synth --preset tiny --seed 3 "
                                  "--frames_per_side 8 --output " +
                                  ShellQuote(row_));
    ASSERT_EQ(synth.exit_code, 0) << synth.output;
  }
  std::unique_ptr<test::TempDir> dir_;
  std::string row_;
};

TEST_F(SingleSide, UnknownSideAndMissingRowAreUsageErrors) {
  const std::string script =
      ShellQuote(test::SourceDir() + "/scripts/reconstruct_side.sh");
  const std::string env =
      "TREEMORPH=" + ShellQuote(test::TreemorphExecutable()) + " ";
  const auto side = RunCommand(env + script + " " + ShellQuote(row_) +
                               " left " + ShellQuote(dir_->path() + "/ws"));
  EXPECT_EQ(side.exit_code, 2) << side.output;
  EXPECT_NE(side.output.find("SIDE must be front or back"), std::string::npos);
  const auto row = RunCommand(env + script + " " +
                              ShellQuote(dir_->path() + "/nope") + " front " +
                              ShellQuote(dir_->path() + "/ws"));
  EXPECT_NE(row.exit_code, 0);
  EXPECT_NE(row.output.find("error:"), std::string::npos) << row.output;
}

TEST_F(SingleSide, TooFewFramesIsAClearError) {
  // A side with only two frames cannot be reconstructed: the script must
  // stop with the stage named, not crash.
  const std::string small = dir_->path() + "/small";
  fs::create_directories(small + "/front/color");
  fs::create_directories(small + "/front/depth");
  fs::copy_file(row_ + "/rig.json", small + "/rig.json");
  fs::copy(row_ + "/back", small + "/back", fs::copy_options::recursive);
  int n = 0;
  for (const auto& e : fs::directory_iterator(row_ + "/front/color")) {
    (void)e;
    ++n;
  }
  ASSERT_GT(n, 2);
  for (const char* stem : {"000000", "000001"}) {
    fs::copy_file(row_ + "/front/color/" + stem + ".png",
                  small + "/front/color/" + stem + ".png");
    fs::copy_file(row_ + "/front/depth/" + stem + ".png",
                  small + "/front/depth/" + stem + ".png");
  }
  const auto rec = RunCommand(
      "TREEMORPH=" + ShellQuote(test::TreemorphExecutable()) + " " +
      ShellQuote(test::SourceDir() + "/scripts/reconstruct_side.sh") + " " +
      ShellQuote(small) + " front " + ShellQuote(dir_->path() + "/ws_small"));
  EXPECT_NE(rec.exit_code, 0);
  EXPECT_NE(rec.output.find("error: stage"), std::string::npos) << rec.output;
}

TEST_F(SingleSide, DepthAllZeroFallsBackToStockAndNeverGivesAMetricModel) {
  // A side whose depth frames are all zero: the fast path cannot place a
  // frame, says so naming the frames, and falls back to stock SfM; depth_ba
  // then has no depth to make the model metric and stops with a clear
  // error instead of writing a model of unknown scale.
  const std::string flat = dir_->path() + "/flat";
  fs::copy(row_, flat, fs::copy_options::recursive);
  const Rig rig = ReadRig(flat + "/rig.json");
  for (const auto& e : fs::directory_iterator(flat + "/front/depth")) {
    const cv::Mat d = ReadDepthPng(e.path().string(), rig.depth_scale);
    WriteDepthPng(e.path().string(), cv::Mat::zeros(d.size(), CV_32F),
                  rig.depth_scale);
  }
  const std::string ws = dir_->path() + "/ws_flat";
  const auto rec = RunCommand(
      "TREEMORPH=" + ShellQuote(test::TreemorphExecutable()) + " " +
      ShellQuote(test::SourceDir() + "/scripts/reconstruct_side.sh") + " " +
      ShellQuote(flat) + " front " + ShellQuote(ws) + " --sfm fast");
  EXPECT_NE(rec.exit_code, 0) << rec.output;
  EXPECT_NE(rec.output.find("warning: the fast path cannot reconstruct"),
            std::string::npos) << rec.output;
  EXPECT_NE(rec.output.find("000000.png"), std::string::npos) << rec.output;
  EXPECT_NE(rec.output.find("falling back to the stock path"),
            std::string::npos) << rec.output;
  EXPECT_NE(rec.output.find("error: stage"), std::string::npos) << rec.output;
  EXPECT_FALSE(fs::exists(ws + "/front/metric/images.bin")) << rec.output;
}

TEST_F(SingleSide, FastPathReportsEveryFramesPath) {
  // The fixture's 8 frames span the whole row (1.2 m apart: no SfM path
  // registers them); the tiny preset's own 36 frames overlap.
  const std::string row = dir_->path() + "/row36";
  const auto synth = RunCommand(ShellQuote(test::TreemorphExecutable()) +
                                " synth --preset tiny --seed 3 --output " +
                                ShellQuote(row));
  ASSERT_EQ(synth.exit_code, 0) << synth.output;
  const std::string ws = dir_->path() + "/ws_fast";
  const auto rec = RunCommand(
      "TREEMORPH=" + ShellQuote(test::TreemorphExecutable()) + " " +
      ShellQuote(test::SourceDir() + "/scripts/reconstruct_side.sh") + " " +
      ShellQuote(row) + " front " + ShellQuote(ws) + " --sfm fast");
  ASSERT_EQ(rec.exit_code, 0) << rec.output;
  EXPECT_NE(rec.output.find("fast path: odometry poses"), std::string::npos)
      << rec.output;
  std::ifstream in(ws + "/front/depth_ba_report.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  const nlohmann::json& sfm = j.at("sfm");
  EXPECT_EQ(sfm.at("path"), "fast");
  EXPECT_EQ(sfm.at("num_frames").get<int>(), 36);
  EXPECT_EQ(sfm.at("num_placed_by_odometry").get<int>() +
                sfm.at("num_registered_by_image_registrator").get<int>() +
                sfm.at("num_not_registered").get<int>(),
            36);
  EXPECT_GE(sfm.at("num_placed_by_odometry").get<int>(), 30) << sfm.dump(2);
  // Metric: the camera centres against the truth (ATE 4.7-7.5 mm measured on
  // seed 1's two sides at 320x240).
  const auto ate = RunCommand(
      ShellQuote(test::TreemorphExecutable()) +
      " evaluate_trajectory --ground_truth " +
      ShellQuote(row + "/ground_truth.json") + " --side front --input_path " +
      ShellQuote(ws + "/front/metric") + " --output " +
      ShellQuote(ws + "/ate.json"));
  ASSERT_EQ(ate.exit_code, 0) << ate.output;
  std::ifstream ate_in(ws + "/ate.json");
  const nlohmann::json a = nlohmann::json::parse(ate_in);
  EXPECT_LT(a["ate_rms_m"].get<double>(), 0.015) << a.dump(2);
  EXPECT_LT(std::abs(a["scale_error_percent"].get<double>()), 0.5) << a.dump(2);
}

}  // namespace
}  // namespace treemorph
