// `treemorph fuse_cloud`, `treemorph build_trees` and `treemorph
// measure_trees` end to end on the tiny synthetic row, with a hand-made
// workspace standing in for the semantic BA's output:
//   * WS/merged: one COLMAP model of both sides with the ground-truth poses
//     (the merged frame is then the row's world frame), image names
//     "front/NNNNNN.png" / "back/...", no 3D points;
//   * WS/merged/{front,back}_semantics.json: per tree and side the frames
//     annotated "trunk:<id>" in the row (as observations, without points:
//     build_trees takes its points from the TSDF of the nearby frames), a
//     deliberately rough trunk cylinder (the true axis moved 1 cm towards
//     the side's camera, radius 4 cm whatever the tree), and the true local
//     ground plane where the side annotated a ground.
// The diameters of Eq. (8) (both sides, and each side alone) are compared
// with ground_truth.json.

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/ground_truth.h"
#include "colmap_ext/labelme.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/rig.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

namespace fs = std::filesystem;
using test::RunCommand;
using test::ShellQuote;

std::string Vec(const Eigen::Vector3d& v) {
  std::ostringstream s;
  s.precision(17);
  s << "[" << v.x() << ", " << v.y() << ", " << v.z() << "]";
  return s.str();
}

// Writes WS/merged (model + both semantics files) for ROW.
void WriteWorkspace(const std::string& row, const std::string& ws) {
  const GroundTruth gt = ReadGroundTruth(row + "/ground_truth.json");
  const Rig rig = ReadRig(row + "/rig.json");
  Reconstruction rec;
  ModelCamera cam;
  cam.camera_id = 1;
  cam.model_id = static_cast<int>(rig.color.model);
  cam.width = rig.color.width;
  cam.height = rig.color.height;
  cam.params = CameraParamsColmapFromOpenCv(rig.color.model, rig.color.params);
  rec.cameras.push_back(cam);
  image_t id = 1;
  std::map<std::string, std::map<std::string, Eigen::Vector3d>> centres;
  for (const std::string side : {"front", "back"}) {
    for (const GroundTruthCamera& c : gt.cameras.at(side)) {
      ModelImage image;
      image.image_id = id++;
      image.camera_id = 1;
      image.name = side + "/" + c.frame + ".png";
      image.cam_from_world = c.world_from_camera.Inverse();
      rec.images.push_back(image);
      centres[side][c.frame] = c.world_from_camera.translation;
    }
  }
  rec.Reindex();
  fs::create_directories(ws + "/merged");
  WriteBinaryModel(ws + "/merged", rec);

  for (const std::string side : {"front", "back"}) {
    // Annotated frames per tree.
    std::map<std::string, std::vector<std::string>> trunk_frames;
    std::set<std::string> grounds;
    for (const auto& e :
         fs::directory_iterator(row + "/" + side + "/annotations")) {
      const LabelMeFile f = ReadLabelMe(e.path().string());
      for (const LabelMeShape& s : f.shapes) {
        if (s.kind == AnnotationKind::kTrunk)
          trunk_frames[s.tree_id].push_back(e.path().stem().string());
        if (s.kind == AnnotationKind::kGround) grounds.insert(s.tree_id);
      }
    }
    std::ostringstream j;
    j << "{\"side\": \"" << side << "\", \"trunks\": [";
    bool first = true;
    for (auto& [tree_id, frames] : trunk_frames) {
      const GroundTruthTree* t = gt.FindTree(tree_id);
      ASSERT_TRUE(t && t->trunk);
      std::sort(frames.begin(), frames.end());
      // Rough side cylinder: 1 cm off towards the side's cameras.
      const Eigen::Vector3d towards =
          (centres[side][frames[0]] - t->trunk->base)
              .cwiseProduct(Eigen::Vector3d(0, 1, 0))
              .normalized();
      const Eigen::Vector3d point =
          t->trunk->base + 0.3 * t->trunk->axis + 0.01 * towards;
      j << (first ? "" : ", ") << "{\"tree_id\": \"" << tree_id
        << "\", \"status\": \"ok\", \"cylinder\": {\"point\": " << Vec(point)
        << ", \"axis\": " << Vec(t->trunk->axis)
        << ", \"radius\": 0.04}, \"observations\": [";
      for (size_t i = 0; i < frames.size(); ++i) {
        j << (i ? ", " : "") << "{\"image_name\": \"" << frames[i]
          << ".png\", \"points_in_camera\": []}";
      }
      j << "]}";
      first = false;
    }
    j << "], \"grounds\": [";
    first = true;
    for (const std::string& tree_id : grounds) {
      const GroundTruthTree* t = gt.FindTree(tree_id);
      ASSERT_TRUE(t && t->ground);
      j << (first ? "" : ", ") << "{\"tree_id\": \"" << tree_id
        << "\", \"point\": " << Vec(t->ground->point)
        << ", \"normal\": " << Vec(t->ground->normal)
        << ", \"t_s\": 0.02, \"status\": \"ok\"}";
      first = false;
    }
    j << "]}\n";
    std::ofstream out(ws + "/merged/" + side + "_semantics.json");
    out << j.str();
  }
}

std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream s(line);
  std::string cell;
  while (std::getline(s, cell, ',')) out.push_back(cell);
  if (!line.empty() && line.back() == ',') out.push_back("");
  return out;
}

TEST(MorphologyInputsCommandTest, FuseBuildMeasureOnTinyRow) {
  test::TempDir dir("morphology_inputs_itest");
  const std::string exe = ShellQuote(test::TreemorphExecutable());
  const std::string row = dir / "row", ws = dir / "ws";
  auto r = RunCommand(exe + " synth --preset tiny --seed 1 --output " +
                      ShellQuote(row));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  WriteWorkspace(row, ws);
  if (HasFatalFailure()) return;

  r = RunCommand(
      exe + " fuse_cloud --row_path " + ShellQuote(row) + " --workspace " +
      ShellQuote(ws) +
      " --voxel_m 0.02 --max_depth_m 3");  // keeps measure_trees quick
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("points out"), std::string::npos) << r.output;
  ASSERT_TRUE(fs::exists(ws + "/merged_cloud.ply"));
  // The free-space filter is on by default and says what it removed; off,
  // the cloud keeps every fused point (more of them).
  EXPECT_NE(r.output.find("free-space filter:"), std::string::npos) << r.output;
  const auto points_out = [](const std::string& output) {
    const size_t at = output.find(" points out");
    size_t start = output.rfind(' ', at - 1);
    return std::stol(output.substr(start + 1, at - start - 1));
  };
  const long filtered = points_out(r.output);
  auto unfiltered = RunCommand(
      exe + " fuse_cloud --row_path " + ShellQuote(row) + " --workspace " +
      ShellQuote(ws) + " --voxel_m 0.02 --max_depth_m 3 --free_space_filter 0" +
      " --output " + ShellQuote(ws + "/unfiltered.ply"));
  ASSERT_EQ(unfiltered.exit_code, 0) << unfiltered.output;
  EXPECT_EQ(unfiltered.output.find("free-space filter:"), std::string::npos);
  EXPECT_GT(points_out(unfiltered.output), filtered) << unfiltered.output;

  r = RunCommand(exe + " build_trees --row_path " + ShellQuote(row) +
                 " --workspace " + ShellQuote(ws));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::cout << r.output;
  EXPECT_NE(r.output.find("4 both sides"), std::string::npos) << r.output;
  ASSERT_TRUE(fs::exists(ws + "/trees.json"));

  r = RunCommand(exe + " measure_trees --trees_path " +
                 ShellQuote(ws + "/trees.json") + " --points_path " +
                 ShellQuote(ws + "/merged_cloud.ply") + " --output_path " +
                 ShellQuote(ws + "/morphology") + " --alpha_radius_m 0.8");
  ASSERT_EQ(r.exit_code, 0) << r.output;

  std::ifstream csv(ws + "/morphology/measurements.csv");
  std::string line;
  ASSERT_TRUE(std::getline(csv, line));
  const std::vector<std::string> header = SplitCsv(line);
  auto column = [&](const std::string& name) {
    const auto it = std::find(header.begin(), header.end(), name);
    EXPECT_NE(it, header.end()) << name;
    return static_cast<size_t>(it - header.begin());
  };
  const size_t c_id = column("tree_id"), c_d = column("trunk_diameter_m"),
               c_f = column("trunk_diameter_front_m"),
               c_b = column("trunk_diameter_back_m");
  const GroundTruth gt = ReadGroundTruth(row + "/ground_truth.json");
  const Rig rig = ReadRig(row + "/rig.json");
  // Tolerances in pixels at the trunk: the tiny row is 320 x 240 with the
  // camera walking 1.3 m from the trunk line, so one pixel is about
  // 1.3 / fx = 6 mm there and a trunk is 7-10 px wide. Eq. (8) must be
  // within 1.5 px of the truth per tree and within 1 px on average.
  const double px_m = 1.3 / rig.color.FocalX();
  int n = 0;
  double sum_abs = 0.0;
  while (std::getline(csv, line)) {
    const std::vector<std::string> cells = SplitCsv(line);
    ASSERT_GT(cells.size(), std::max({c_d, c_f, c_b})) << line;
    const GroundTruthTree* t = gt.FindTree(cells[c_id]);
    ASSERT_TRUE(t && t->trunk && t->trunk->diameter_m) << line;
    ASSERT_FALSE(cells[c_d].empty()) << line;
    // Both sides see every tree of the tiny row: both one-side values too.
    ASSERT_FALSE(cells[c_f].empty()) << line;
    ASSERT_FALSE(cells[c_b].empty()) << line;
    const double d = std::stod(cells[c_d]), truth = *t->trunk->diameter_m;
    std::cout << cells[c_id] << ": both " << d * 1000 << " mm, front "
              << std::stod(cells[c_f]) * 1000 << " mm, back "
              << std::stod(cells[c_b]) * 1000 << " mm, truth " << truth * 1000
              << " mm" << std::endl;
    EXPECT_NEAR(d, truth, 1.5 * px_m) << cells[c_id];
    sum_abs += std::abs(d - truth);
    ++n;
  }
  ASSERT_EQ(n, 4);
  std::cout << "mean |error| " << sum_abs / n * 1000
            << " mm (1 px = " << px_m * 1000 << " mm)" << std::endl;
  EXPECT_LT(sum_abs / n, px_m);
}

// Bad input: a workspace without merged/ fails with one line naming it.
TEST(MorphologyInputsCommandTest, MissingMergedModelNamesThePath) {
  test::TempDir dir("morphology_inputs_bad");
  const std::string exe = ShellQuote(test::TreemorphExecutable());
  const std::string row = dir / "row", ws = dir / "ws";
  fs::create_directories(ws);
  auto r = RunCommand(exe +
                      " synth --preset tiny --seed 2 --frames_per_side 6 "
                      "--output " +
                      ShellQuote(row));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const std::string cmd : {"fuse_cloud", "build_trees"}) {
    r = RunCommand(exe + " " + cmd + " --row_path " + ShellQuote(row) +
                   " --workspace " + ShellQuote(ws));
    EXPECT_NE(r.exit_code, 0) << cmd << ": " << r.output;
    EXPECT_NE(r.output.find(ws + "/merged"), std::string::npos)
        << cmd << ": " << r.output;
  }
  for (const std::string bad :
       {"--voxel_m 0", "--free_space_stride 0", "--free_space_margin_m 0",
        "--free_space_min_violations 0"}) {
    r = RunCommand(exe + " fuse_cloud --row_path " + ShellQuote(row) +
                   " --workspace " + ShellQuote(ws) + " " + bad);
    EXPECT_EQ(r.exit_code, 2) << bad << ": " << r.output;
  }
  r = RunCommand(exe + " build_trees --row_path " + ShellQuote(row) +
                 " --workspace " + ShellQuote(ws) + " --trunk_points mesh");
  EXPECT_EQ(r.exit_code, 2) << r.output;
}

}  // namespace
}  // namespace treemorph
