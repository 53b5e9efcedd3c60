// The whole single-side chain on the `tiny` synthetic preset: synth ->
// scripts/reconstruct_side.sh (stock COLMAP SfM + treemorph depth_ba) ->
// evaluate_trajectory against ground truth.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "tests/test_support.h"

namespace treemorph {
namespace {

namespace fs = std::filesystem;
using test::RunCommand;
using test::ShellQuote;

nlohmann::json ReadJson(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

class SingleSide : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (test::ColmapExecutable().empty()) return;
    dir_ = new test::TempDir("treemorph_single_side");
    row_ = dir_->path() + "/row";
    ws_ = dir_->path() + "/ws";
    const auto synth = RunCommand(ShellQuote(test::TreemorphExecutable()) +
                                  " synth --preset tiny --seed 3 --output " +
                                  ShellQuote(row_));
    ASSERT_EQ(synth.exit_code, 0) << synth.output;
    const auto rec = RunCommand(
        "TREEMORPH=" + ShellQuote(test::TreemorphExecutable()) + " " +
        ShellQuote(test::SourceDir() + "/scripts/reconstruct_side.sh") + " " +
        ShellQuote(row_) + " front " + ShellQuote(ws_));
    log_ = rec.output;
    exit_code_ = rec.exit_code;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  void SetUp() override {
    if (test::ColmapExecutable().empty()) GTEST_SKIP() << "colmap not found";
    ASSERT_EQ(exit_code_, 0) << log_;
  }

  static test::TempDir* dir_;
  static std::string row_, ws_, log_;
  static int exit_code_;
};

test::TempDir* SingleSide::dir_ = nullptr;
std::string SingleSide::row_, SingleSide::ws_, SingleSide::log_;
int SingleSide::exit_code_ = -1;

TEST_F(SingleSide, StockModelAndMetricModelExist) {
  for (const char* m : {"/front/sparse/0", "/front/metric"}) {
    EXPECT_TRUE(fs::exists(ws_ + m + std::string("/images.bin"))) << m;
  }
  const auto info = RunCommand(ShellQuote(test::TreemorphExecutable()) +
                               " model_info --input_path " +
                               ShellQuote(ws_ + "/front/metric"));
  ASSERT_EQ(info.exit_code, 0) << info.output;
  EXPECT_NE(info.output.find("Registered images"), std::string::npos);
}

TEST_F(SingleSide, DepthBaIsMetric) {
  const std::string out = dir_->path() + "/eval.json";
  const auto eval = RunCommand(
      ShellQuote(test::TreemorphExecutable()) +
      " evaluate_trajectory --ground_truth " + ShellQuote(row_ + "/ground_truth.json") +
      " --input_path " + ShellQuote(ws_ + "/front/metric") +
      " --side front --alignment se3 --output " + ShellQuote(out));
  ASSERT_EQ(eval.exit_code, 0) << eval.output;
  const auto j = ReadJson(out);
  const auto gt = ReadJson(row_ + "/ground_truth.json");
  const size_t frames = gt["cameras"]["front"].size();
  EXPECT_GE(j["poses"].get<size_t>(), frames * 9 / 10) << "registered too few";
  // Thresholds from the sensor: stereo depth noise at ~1.3 m is a few mm per
  // keypoint and thousands of keypoints average it out; 1 % scale and 2 cm
  // ATE leave room for the tiny preset's short, low-texture side.
  EXPECT_LT(std::abs(j["scale_error_percent"].get<double>()), 1.0);
  EXPECT_LT(j["ate_rms_m"].get<double>(), 0.02);
  const auto report = ReadJson(ws_ + "/front/depth_ba_report.json");
  EXPECT_GT(report["num_depth_residuals"].get<int>(), 500);
  EXPECT_LT(report["rms_reprojection_px"].get<double>(), 1.5);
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

}  // namespace
}  // namespace treemorph
