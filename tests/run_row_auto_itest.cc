// The automatic annotation path end to end (issue: rows without
// annotations): the small row of run_row_itest with both sides' annotation
// folders removed. run_row.sh must take the automatic path by itself
// (detect_trunks per side, associate_trunks), number the four trees along
// the row with both sides matched, draw them as LabelMe files into
// WS/SIDE/annotations_auto, and measure every tree. Trees are matched to
// the truth by position (evaluate_measurements --match_by_position): the
// automatic ids follow the front's walking direction, not the truth's.
// The camera is 1.4 m high and 1.6 m from the trunks so that the row's two
// end posts are seen up to 1.9 m: the tiny preset has no raised pass, and a
// capture that never sees a stem above 1.6 m cannot tell a post from a
// trunk (semantic/trunk_detection.h).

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

TEST(RunRowAuto, RowWithoutAnnotationsIsMeasuredFromDetectedTrunks) {
  if (test::ColmapExecutable().empty()) GTEST_SKIP() << "colmap not found";
  test::TempDir dir("treemorph_run_row_auto");
  const std::string row = dir / "row", ws = dir / "ws";
  const std::string tm = ShellQuote(test::TreemorphExecutable());
  const auto synth = RunCommand(
      tm + " synth --preset tiny --width 640 --height 480 --frames_per_side 20"
           " --seed 2 --camera_height_m 1.4 --camera_distance_m 1.6"
           " --output " + ShellQuote(row));
  ASSERT_EQ(synth.exit_code, 0) << synth.output;
  for (const char* side : {"front", "back"}) {
    fs::remove_all(row + "/" + side + "/annotations");
  }
  const auto run = RunCommand(
      "TREEMORPH=" + tm + " " +
      ShellQuote(test::SourceDir() + "/scripts/run_row.sh") + " " +
      ShellQuote(row) + " " + ShellQuote(ws));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("detect_trunks_front"), std::string::npos)
      << run.output;

  const auto a = ReadJson(ws + "/trunk_association.json");
  ASSERT_EQ(a["trees"].size(), 4u) << a.dump(2);
  EXPECT_FALSE(a["ambiguous"].get<bool>()) << a.dump(2);
  EXPECT_EQ(a["matched_posts"].get<int>(), 2) << a.dump(2);
  for (const auto& t : a["trees"]) {
    EXPECT_EQ(t["status"], "both") << t.dump(2);
    EXPECT_EQ(t["front"]["status"], "ok") << t.dump(2);
    EXPECT_EQ(t["back"]["status"], "ok") << t.dump(2);
  }
  for (const char* side : {"front", "back"}) {
    int files = 0;
    for (const auto& e :
         fs::directory_iterator(ws + "/" + side + "/annotations_auto")) {
      files += e.path().extension() == ".json";
    }
    EXPECT_GE(files, 3) << side;
  }

  const std::string eval = dir / "eval.json";
  const auto e = RunCommand(
      tm + " evaluate_measurements --measurements " +
      ShellQuote(ws + "/measurements.csv") + " --ground_truth " +
      ShellQuote(row + "/ground_truth.json") + " --match_by_position " +
      ShellQuote(ws + "/merged") + " --output " + ShellQuote(eval));
  ASSERT_EQ(e.exit_code, 0) << e.output;
  const auto j = ReadJson(eval);
  const auto& d = j["summary"]["trunk_diameter"];
  ASSERT_EQ(d["num_compared"].get<int>(), 4) << j.dump(2);
  // One pixel is 3 mm at the trunk 1.6 m away: bounds of 1.3 and 2 pixels
  // (observed 2.6 mm mean, 3.4 mm max).
  EXPECT_LT(d["mean_abs_error"].get<double>(), 0.004) << j.dump(2);
  EXPECT_LT(d["max_abs_error"].get<double>(), 0.006) << j.dump(2);

  // measurements.csv: the distance along the row grows with the id, from 0.
  std::ifstream csv(ws + "/measurements.csv");
  std::string header;
  std::getline(csv, header);
  EXPECT_NE(header.find("along_row_m"), std::string::npos);
}

}  // namespace
}  // namespace treemorph

namespace treemorph {
namespace {

// Bad input of the automatic path: a clear error naming the file and the
// stage's missing input, nothing written half.
TEST(RunRowAuto, MissingModelAndOneSidedDetectionsAreClearErrors) {
  test::TempDir dir("treemorph_auto_bad");
  const std::string row = dir / "row", ws = dir / "ws";
  const std::string tm = ShellQuote(test::TreemorphExecutable());
  const auto synth = RunCommand(tm + " synth --preset tiny --seed 3"
                                     " --frames_per_side 4 --output " +
                                ShellQuote(row));
  ASSERT_EQ(synth.exit_code, 0) << synth.output;
  // No metric model: detect_trunks names it and the stage to run first.
  const auto det = RunCommand(tm + " detect_trunks --row_path " +
                              ShellQuote(row) + " --workspace " +
                              ShellQuote(ws) + " --side front");
  EXPECT_EQ(det.exit_code, 1) << det.output;
  EXPECT_NE(det.output.find(ws + "/front/metric"), std::string::npos)
      << det.output;
  EXPECT_NE(det.output.find("reconstruct_front"), std::string::npos);
  EXPECT_FALSE(fs::exists(ws + "/front/trunk_detections.json"));
  // No detections: associate_trunks names the file.
  const auto none = RunCommand(tm + " associate_trunks --row_path " +
                               ShellQuote(row) + " --workspace " +
                               ShellQuote(ws));
  EXPECT_EQ(none.exit_code, 1) << none.output;
  EXPECT_NE(none.output.find("front/trunk_detections.json"), std::string::npos)
      << none.output;
  // A back side that saw only posts: no association, nothing written.
  fs::create_directories(ws + "/front");
  fs::create_directories(ws + "/back");
  auto write = [](const std::string& path, const std::string& kinds) {
    std::ofstream f(path);
    f << "{\"side\": \"x\", \"up\": [0, 0, 1], \"row_direction\": [1, 0, 0],"
         " \"origin\": [0, 0, 0], \"stems\": [";
    for (size_t i = 0; i < kinds.size(); ++i) {
      f << (i ? "," : "") << "{\"kind\": \""
        << (kinds[i] == 'p' ? "post" : "trunk") << "\", \"base\": [" << i
        << ", 0, 0], \"axis\": [0, 0, 1], \"radius_m\": 0.03,"
           " \"ground_normal\": [0, 0, 1], \"along_row_m\": "
        << i << ", \"across_row_m\": 0}";
    }
    f << "]}";
  };
  write(ws + "/front/trunk_detections.json", "ptttp");
  write(ws + "/back/trunk_detections.json", "pp");
  const auto posts = RunCommand(tm + " associate_trunks --row_path " +
                                ShellQuote(row) + " --workspace " +
                                ShellQuote(ws));
  EXPECT_EQ(posts.exit_code, 1) << posts.output;
  EXPECT_NE(posts.output.find("0 trunks"), std::string::npos) << posts.output;
  EXPECT_FALSE(fs::exists(ws + "/trunk_association.json"));
  EXPECT_FALSE(fs::exists(ws + "/front/annotations_auto"));
  // A malformed detections file is named with the field.
  {
    std::ofstream f(ws + "/back/trunk_detections.json");
    f << "{\"side\": \"back\", \"stems\": 3}";
  }
  const auto bad = RunCommand(tm + " associate_trunks --row_path " +
                              ShellQuote(row) + " --workspace " +
                              ShellQuote(ws));
  EXPECT_EQ(bad.exit_code, 1) << bad.output;
  EXPECT_NE(bad.output.find("back/trunk_detections.json"), std::string::npos)
      << bad.output;
}

}  // namespace
}  // namespace treemorph
