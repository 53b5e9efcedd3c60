// Bad input of the single-side chain (scripts/reconstruct_side.sh: stock
// COLMAP SfM + treemorph depth_ba): too few frames, an unknown side, a
// missing row.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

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

}  // namespace
}  // namespace treemorph
