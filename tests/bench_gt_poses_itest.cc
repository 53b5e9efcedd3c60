// scripts/bench_gt_poses.sh on bad input: without arguments it prints its
// usage, and a row without ground_truth.json is refused in one line naming
// the file. (Its stages are the pipeline's, tested with run_row.)

#include <gtest/gtest.h>

#include <filesystem>

#include "tests/test_support.h"

namespace treemorph {
namespace {

using test::RunCommand;
using test::ShellQuote;

std::string Script() {
  return ShellQuote(test::SourceDir() + "/scripts/bench_gt_poses.sh");
}

TEST(BenchGtPoses, UsageAndARowWithoutGroundTruth) {
  const auto usage = RunCommand(Script());
  EXPECT_EQ(usage.exit_code, 2) << usage.output;
  EXPECT_NE(usage.output.find("bench_gt_poses.sh ROW WORKSPACE"),
            std::string::npos)
      << usage.output;

  test::TempDir dir("bench_gt_poses_itest");
  std::filesystem::create_directories(dir / "row");
  const auto r = RunCommand("TREEMORPH=" +
                            ShellQuote(test::TreemorphExecutable()) + " " +
                            Script() + " " + ShellQuote(dir / "row") + " " +
                            ShellQuote(dir / "ws"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find(dir / "row/ground_truth.json"), std::string::npos)
      << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir / "ws")) << r.output;
}

}  // namespace
}  // namespace treemorph
