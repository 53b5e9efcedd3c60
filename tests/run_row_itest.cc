// The main job end to end on a small synthetic row (the `tiny` preset's 4
// trees at the 640x480 of a RealSense colour stream, 20 frames per side):
// scripts/run_row.sh (stock COLMAP SfM and depth-aware BA per side, depth
// refinement, annotations, trunk and ground fitting, initial transformation,
// semantic BA, merged cloud, Eq. (8), morphology, report, evaluation), then
// the per-tree errors against ground_truth.json; its resumability; and a
// corrupted input that must fail naming the file and the stage.
//
// One test function per run: ctest runs every test in its own process, so a
// shared fixture would reconstruct the row once per test.

#include <gtest/gtest.h>

#include <cmath>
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

std::string RunRow(const std::string& row, const std::string& ws,
                   const std::string& extra = "") {
  return "TREEMORPH=" + ShellQuote(test::TreemorphExecutable()) + " " +
         ShellQuote(test::SourceDir() + "/scripts/run_row.sh") + " " +
         ShellQuote(row) + " " + ShellQuote(ws) + extra;
}

// Why 640x480 and not the tiny preset's 320x240: at 320x240 a trunk is
// 8-14 px wide and one pixel is ~6 mm at the trunk, so single-side fits are
// at the resolution limit and repeated runs of the same row (stock COLMAP
// is not deterministic with threads) spread from 3 to 18 mm of mean
// diameter error, with one side's fit of one tree off by a factor of two;
// a test with bounds that admit that checks nothing. At 640x480 repeated
// runs of this row agree to 0.1 mm (1.46 / 1.43 mm mean, 2.39 / 2.34 mm
// max; scale errors 0.04-0.06 %, ATE 1-2.4 mm), so the bounds below are
// about twice what was observed and still test the accuracy.
TEST(RunRow, SmallRowEndToEndAgainstGroundTruth) {
  if (test::ColmapExecutable().empty()) GTEST_SKIP() << "colmap not found";
  test::TempDir dir("treemorph_run_row");
  const std::string row = dir / "row", ws = dir / "ws";
  const auto synth = RunCommand(
      ShellQuote(test::TreemorphExecutable()) +
      " synth --preset tiny --width 640 --height 480 --frames_per_side 20"
      " --seed 2 --output " + ShellQuote(row));
  ASSERT_EQ(synth.exit_code, 0) << synth.output;
  const auto run = RunCommand(RunRow(row, ws));
  ASSERT_EQ(run.exit_code, 0) << run.output;

  // Every stage ran and was timed; config.json was written with defaults.
  const auto timings = ReadJson(ws + "/timings.json");
  for (const char* stage :
       {"validate", "reconstruct_front", "reconstruct_back",
        "refine_depth_front", "semantics_back", "align_sides", "semantic_ba",
        "fuse_cloud", "build_trees", "measure_trees", "report", "evaluate"}) {
    ASSERT_TRUE(timings["stages"].contains(stage)) << stage;
    EXPECT_EQ(timings["stages"][stage]["status"], "ran") << stage;
    EXPECT_TRUE(fs::exists(ws + "/logs/" + stage + ".log")) << stage;
  }
  EXPECT_TRUE(fs::exists(ws + "/config.json"));
  EXPECT_TRUE(fs::exists(ws + "/report.html"));

  // Single side (Eq. (2)): metric, see single_side_itest for the bounds.
  for (const char* side : {"front", "back"}) {
    const std::string out = dir / (std::string(side) + "_eval.json");
    const auto eval = RunCommand(
        ShellQuote(test::TreemorphExecutable()) +
        " evaluate_trajectory --ground_truth " +
        ShellQuote(row + "/ground_truth.json") + " --input_path " +
        ShellQuote(ws + "/" + side + "/metric") + " --side " + side +
        " --alignment se3 --output " + ShellQuote(out));
    ASSERT_EQ(eval.exit_code, 0) << eval.output;
    const auto j = ReadJson(out);
    // Observed: scale errors 0.04-0.06 %, ATE 1.1-2.4 mm.
    EXPECT_LT(std::abs(j["scale_error_percent"].get<double>()), 0.3) << side;
    EXPECT_LT(j["ate_rms_m"].get<double>(), 0.006) << side;
  }

  // Merge (Eqs. (5)-(7), (9)): all four trees seen from both sides. The
  // merged cameras of both sides, after one SE(3), against the truth: the
  // semantic BA keeps the sides' relative tilt and height (semantic_ba.h);
  // on this row Eq. (9) as solved turns the back side by 57 mrad, and the
  // ATE is then 17.6 mm, against 2.7 mm (3.5 mm after the initial
  // transformation alone).
  {
    const std::string out = dir / "merged_eval.json";
    const auto eval = RunCommand(
        ShellQuote(test::TreemorphExecutable()) +
        " evaluate_trajectory --ground_truth " +
        ShellQuote(row + "/ground_truth.json") + " --input_path " +
        ShellQuote(ws + "/merged") + " --alignment se3 --output " +
        ShellQuote(out));
    ASSERT_EQ(eval.exit_code, 0) << eval.output;
    const auto j = ReadJson(out);
    EXPECT_EQ(j["poses"].get<int>(), 40) << j.dump(2);
    EXPECT_LT(j["ate_rms_m"].get<double>(), 0.006) << j.dump(2);
  }
  // The trunks' front/back axis distance at the measurement height is
  // between the two sides' own fits, whose depth-noise bias keeps it at
  // 2-6.5 mm even on the true poses of the rendered rows; it cannot rank
  // poses at the millimetre (observed here 2.8-3.5 -> 4.1-5.9 mm). It
  // catches a merge that failed.
  const auto alignment = ReadJson(ws + "/alignment.json");
  const auto& after = alignment["summary"]["semantic_ba"];
  ASSERT_EQ(after["num_trees"].get<int>(), 4) << alignment.dump(2);
  EXPECT_LT(after["mean_m"].get<double>(), 0.010)
      << alignment["summary"].dump(2);

  // Per-tree diameters (Eq. (8)) against the ground truth: every tree
  // measured; observed 1.43-1.46 mm mean, 2.34-2.39 mm max (one pixel is
  // ~3 mm at the trunk). The paper's field figure is 4.9 mm mean.
  const auto e = ReadJson(ws + "/evaluation.json");
  const auto& d = e["summary"]["trunk_diameter"];
  ASSERT_EQ(d["num_compared"].get<int>(), 4) << e.dump(2);
  EXPECT_LT(d["mean_abs_error"].get<double>(), 0.003) << e.dump(2);
  EXPECT_LT(d["max_abs_error"].get<double>(), 0.005) << e.dump(2);
  // The tiny preset has no raised pass: a tree whose top no camera saw must
  // be flagged, never given a height that is too low.
  for (const auto& t : e["trees"]) {
    const bool has_height = !t["tree_height"]["measured"].is_null();
    const std::string status = t["status"].get<std::string>();
    EXPECT_TRUE(has_height || status == "top_not_observed" ||
                status.find("fail") != std::string::npos ||
                status.find("no_") == 0)
        << t.dump(2);
    if (status == "top_not_observed") EXPECT_FALSE(has_height) << t.dump(2);
  }

  // Resumable: a second run skips every stage.
  const auto again = RunCommand(RunRow(row, ws));
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_EQ(again.output.find("done in"), std::string::npos) << again.output;
  EXPECT_NE(again.output.find("up to date, skipped"), std::string::npos);
  // --from re-runs that stage and what follows, nothing before it.
  const auto from = RunCommand(RunRow(row, ws, " --from measure_trees"));
  ASSERT_EQ(from.exit_code, 0) << from.output;
  EXPECT_NE(from.output.find("measure_trees: done in"), std::string::npos);
  EXPECT_NE(from.output.find("semantic_ba: before --from, kept"),
            std::string::npos)
      << from.output;
  EXPECT_EQ(from.output.find("build_trees: done in"), std::string::npos);
}

TEST(RunRow, CorruptedDepthFrameFailsNamingTheFileAndTheStage) {
  test::TempDir dir("treemorph_run_row_bad");
  const std::string row = dir / "row", ws = dir / "ws";
  const auto synth = RunCommand(ShellQuote(test::TreemorphExecutable()) +
                                " synth --preset tiny --seed 2 --frames_per_side 8"
                                " --output " + ShellQuote(row));
  ASSERT_EQ(synth.exit_code, 0) << synth.output;
  const std::string bad = row + "/back/depth/000003.png";
  ASSERT_TRUE(fs::exists(bad));
  fs::resize_file(bad, 40);  // a truncated PNG
  const auto run = RunCommand(RunRow(row, ws));
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_NE(run.output.find("stage validate failed"), std::string::npos)
      << run.output;
  EXPECT_NE(run.output.find("000003.png"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("logs/validate.log"), std::string::npos);
  // Nothing was reconstructed from a row that does not validate.
  EXPECT_FALSE(fs::exists(ws + "/front/metric"));
  // A broken configuration is named too.
  {
    std::ofstream cfg(ws + "/config.json");
    cfg << "{\"reconstruct\": {\"sift_max_features\": \"many\"}}";
  }
  const auto cfg_run = RunCommand(RunRow(row, ws));
  EXPECT_EQ(cfg_run.exit_code, 1);
  EXPECT_NE(cfg_run.output.find("config.json"), std::string::npos)
      << cfg_run.output;
  EXPECT_NE(cfg_run.output.find("sift_max_features"), std::string::npos);
}

// --from never runs an earlier stage (a run that reached semantic_ba once
// re-reconstructed a side whose stage had no stamp): it keeps their outputs
// when they exist, and names the first one missing when not.
TEST(RunRow, FromNeverRunsEarlierStagesAndNamesAMissingOutput) {
  test::TempDir dir("treemorph_run_row_from");
  const std::string row = dir / "row", ws = dir / "ws";
  const auto synth = RunCommand(ShellQuote(test::TreemorphExecutable()) +
                                " synth --preset tiny --seed 2 --frames_per_side 8"
                                " --output " + ShellQuote(row));
  ASSERT_EQ(synth.exit_code, 0) << synth.output;
  const auto run = RunCommand(RunRow(row, ws, " --from semantic_ba"));
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_NE(run.output.find("the earlier stage reconstruct_front has not "
                            "produced"),
            std::string::npos)
      << run.output;
  EXPECT_NE(run.output.find("front/sparse/0"), std::string::npos)
      << run.output;
  EXPECT_FALSE(fs::exists(ws + "/front/database.db")) << "a stage ran";
  EXPECT_FALSE(fs::exists(ws + "/logs/reconstruct_front.log"));

  // Models that no run_row made (a user's own) are adopted by --from: a
  // later run without --from keeps them and does not reconstruct over
  // them (the benchmark's 30-tree row restarted its 2 h SfM that way).
  for (const char* side : {"front", "back"}) {
    fs::create_directories(ws + "/" + side + "/sparse/0");
    fs::create_directories(ws + "/" + side + "/metric");
  }
  const auto adopt = RunCommand(RunRow(row, ws, " --from refine_depth_front"));
  EXPECT_EQ(adopt.exit_code, 1) << adopt.output;  // the models are empty
  EXPECT_NE(adopt.output.find("reconstruct_front: before --from, kept "
                              "(adopted"),
            std::string::npos)
      << adopt.output;
  EXPECT_NE(adopt.output.find("stage refine_depth_front failed"),
            std::string::npos)
      << adopt.output;
  const auto later = RunCommand(RunRow(row, ws, " --to reconstruct_back"));
  EXPECT_EQ(later.exit_code, 0) << later.output;
  EXPECT_NE(later.output.find("reconstruct_front: up to date, skipped"),
            std::string::npos)
      << later.output;
  EXPECT_NE(later.output.find("reconstruct_back: up to date, skipped"),
            std::string::npos)
      << later.output;
  EXPECT_NE(later.output.find("validate: done in"), std::string::npos)
      << later.output;  // no outputs: never adopted, it runs
  EXPECT_FALSE(fs::exists(ws + "/front/database.db")) << "a stage ran";
}

}  // namespace
}  // namespace treemorph
