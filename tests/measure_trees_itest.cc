// `treemorph measure_trees` end to end on a small synthetic row: a PLY cloud
// and a trees.json written here; one tree without a ground is reported in
// its status while the other is measured; bad inputs fail with one line
// naming the file.

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "tests/test_support.h"

namespace treemorph {
namespace {

void WriteRow(const test::TempDir& dir) {
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> u(-1, 1);
  std::ostringstream body;
  int n = 0;
  for (int t = 0; t < 2; ++t) {
    const double x0 = 2.0 * t;
    for (int i = 0; i < 300; ++i, ++n) {  // trunk
      const double a = M_PI * (u(rng) + 1);
      body << x0 + 0.03 * std::cos(a) << " " << 0.03 * std::sin(a) << " "
           << 0.35 * (u(rng) + 1) + 0.06 << " 120 80 40\n";
    }
    int made = 0;
    while (made < 3000) {  // crown: ball of radius 0.5 at 1.4 m
      const double x = u(rng), y = u(rng), z = u(rng);
      if (x * x + y * y + z * z > 1) continue;
      body << x0 + 0.5 * x << " " << 0.5 * y << " " << 1.4 + 0.5 * z
           << " 30 160 40\n";
      ++made;
      ++n;
    }
  }
  for (int i = 0; i < 2000; ++i, ++n) {  // flat ground z = 0
    body << 3.0 * u(rng) + 1.0 << " " << 1.5 * u(rng) << " " << 0.005 * u(rng)
         << " 90 70 50\n";
  }
  std::ofstream ply(dir / "cloud.ply");
  ply << "ply\nformat ascii 1.0\nelement vertex " << n
      << "\nproperty float x\nproperty float y\nproperty float z\n"
         "property uchar red\nproperty uchar green\nproperty uchar blue\n"
         "end_header\n"
      << body.str();
  std::ofstream json(dir / "trees.json");
  json << R"({"trees": [
    {"id": "T-01", "trunk": {"point": [0, 0, 0.3], "radius_m": 0.03,
                             "diameter_m": 0.06},
     "ground": {"point": [0, 0, 0], "normal": [0, 0, 1]},
     "ground_back": {"point": [0, 0, 0], "normal": [1, 0, 0]}},
    {"id": "T-02", "trunk": {"point": [2, 0, 0.3]},
     "ground": {"point": [2, 0, 0], "normal": [0, 1, 0.1]}}]})";
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(MeasureTreesCommandTest, MeasuresGoodTreeAndReportsTheFailingOne) {
  test::TempDir dir("measure_trees_itest");
  WriteRow(dir);
  const auto r = test::RunCommand(
      test::ShellQuote(test::TreemorphExecutable()) + " measure_trees" +
      " --trees_path " + test::ShellQuote(dir / "trees.json") +
      " --points_path " + test::ShellQuote(dir / "cloud.ply") +
      " --output_path " + test::ShellQuote(dir / "out") +
      " --alpha_radius_m 0.8");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // Grounds that are no ground for their trunk (failed fits: T-01's back
  // side, T-02's only one) are that tree's problem, said once each; T-02
  // has no ground, T-01 is measured without registering its sides.
  EXPECT_NE(r.output.find("T-01: ground_back left out"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("T-02: ground left out"), std::string::npos)
      << r.output;
  const std::string csv = ReadAll(dir / "out/measurements.csv");
  std::istringstream in(csv);
  std::string header, t1, t2;
  std::getline(in, header);
  std::getline(in, t1);
  std::getline(in, t2);
  EXPECT_EQ(header.rfind("tree_id,trunk_diameter_m,tree_height_m,"
                         "canopy_volume_alpha_m3,canopy_volume_convex_hull_m3,"
                         "canopy_volume_cylinder_m3,alpha_m,status",
                         0),
            0u);
  EXPECT_EQ(t1.rfind("T-01,0.06,", 0), 0u) << t1;
  EXPECT_NE(t1.find(",0.8,ok,"), std::string::npos) << t1;
  EXPECT_EQ(t2.rfind("T-02,,,,,,,no_ground,", 0), 0u) << t2;
  EXPECT_TRUE(std::filesystem::exists(dir / "out/trees/T-01_alpha.ply"));
  EXPECT_TRUE(std::filesystem::exists(dir / "out/trees/T-01_hull.ply"));
  EXPECT_TRUE(std::filesystem::exists(dir / "out/merged_cloud.ply"));
  EXPECT_TRUE(std::filesystem::exists(dir / "out/measurements.json"));
}

TEST(MeasureTreesCommandTest, BadInputsNameTheFile) {
  test::TempDir dir("measure_trees_bad");
  WriteRow(dir);
  {
    std::ofstream bad(dir / "bad.json");
    bad << R"({"trees": [{"id": "T-01"}]})";
  }
  const std::string exe = test::ShellQuote(test::TreemorphExecutable());
  auto r =
      test::RunCommand(exe + " measure_trees --trees_path " +
                       test::ShellQuote(dir / "bad.json") + " --points_path " +
                       test::ShellQuote(dir / "cloud.ply") + " --output_path " +
                       test::ShellQuote(dir / "out"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("bad.json"), std::string::npos) << r.output;
  {
    std::ofstream bad(dir / "broken.ply");
    bad << "ply\nformat ascii 1.0\nelement vertex 5\nproperty float "
           "x\nend_header\n";
  }
  r = test::RunCommand(exe + " measure_trees --trees_path " +
                       test::ShellQuote(dir / "trees.json") +
                       " --points_path " +
                       test::ShellQuote(dir / "broken.ply") +
                       " --output_path " + test::ShellQuote(dir / "out"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("broken.ply"), std::string::npos) << r.output;
  r = test::RunCommand(exe + " measure_trees --trees_path " +
                       test::ShellQuote(dir / "trees.json") +
                       " --output_path " + test::ShellQuote(dir / "out"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  // A bad option value is a usage error naming the option.
  r = test::RunCommand(exe + " measure_trees --trees_path " +
                       test::ShellQuote(dir / "trees.json") +
                       " --points_path " + test::ShellQuote(dir / "cloud.ply") +
                       " --output_path " + test::ShellQuote(dir / "out") +
                       " --surface_smoothing_radius_m -1");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("surface_smoothing_radius_m"), std::string::npos)
      << r.output;
}

}  // namespace
}  // namespace treemorph
