#include "morphology/export.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "morphology/ply_io.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

std::vector<std::string> Split(const std::string& line) {
  std::vector<std::string> cells;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, ',')) cells.push_back(cell);
  if (!line.empty() && line.back() == ',') cells.push_back("");
  return cells;
}

// Two trees: one with a crown, one with too few points (it must fail with a
// reason, the other still measured).
RowMeasurement MeasureTwoTrees(PointCloud* cloud) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<TreeInput> trees(2);
  for (int t = 0; t < 2; ++t) {
    trees[t].seed.id = "T-0" + std::to_string(t + 1);
    trees[t].seed.trunk_point = Eigen::Vector3d(2.0 * t, 0, 0.3);
    trees[t].seed.trunk_radius_m = 0.03;
    trees[t].seed.ground = Plane{};
  }
  trees[0].trunk_diameter_m = 0.061;
  trees[0].trunk_diameter_front_m = 0.064;
  // Crown of tree 1: a solid ball of radius 0.5 at 1.5 m.
  while (cloud->size() < 6000) {
    const Eigen::Vector3d q(u(rng), u(rng), u(rng));
    if (q.norm() < 1)
      cloud->positions.push_back(Eigen::Vector3d(0, 0, 1.5) + 0.5 * q);
  }
  // Tree 2: a handful of points.
  for (int i = 0; i < 10; ++i) {
    cloud->positions.push_back(Eigen::Vector3d(2.0 + 0.01 * i, 0, 1.2));
  }
  cloud->colors.assign(cloud->size(), {10, 200, 30});
  MeasureOptions options;
  options.alpha.fixed_radius_m = 0.8;
  return MeasureTrees(*cloud, trees, options);
}

TEST(ExportTest, CsvHasTheContractColumnsAndEmptyNotZero) {
  PointCloud cloud;
  const RowMeasurement row = MeasureTwoTrees(&cloud);
  ASSERT_EQ(row.trees.size(), 2u);
  EXPECT_EQ(row.trees[0].status, "ok");
  EXPECT_EQ(row.trees[1].status, "too_few_points");
  const std::string csv = MeasurementsCsv(row.trees);
  std::istringstream in(csv);
  std::string header, first, second;
  std::getline(in, header);
  std::getline(in, first);
  std::getline(in, second);
  EXPECT_EQ(
      header.rfind(
          "tree_id,trunk_diameter_m,tree_height_m,canopy_volume_alpha_m3,"
          "canopy_volume_convex_hull_m3,canopy_volume_cylinder_m3,alpha_m,"
          "status,",
          0),
      0u);
  const auto h = Split(header), a = Split(first), b = Split(second);
  ASSERT_EQ(a.size(), h.size());
  ASSERT_EQ(b.size(), h.size());
  EXPECT_EQ(a[0], "T-01");
  EXPECT_EQ(a[1], "0.061");
  EXPECT_EQ(a[6], "0.8");
  EXPECT_EQ(a[7], "ok");
  const double height = std::stod(a[2]);
  EXPECT_NEAR(height, 2.0, 0.02);
  const double alpha_volume = std::stod(a[3]);
  EXPECT_NEAR(alpha_volume, 4.0 / 3.0 * M_PI * 0.125, 0.05);
  EXPECT_GE(std::stod(a[4]), alpha_volume);
  // The failing tree: only id and status; nothing is 0.
  EXPECT_EQ(b[0], "T-02");
  EXPECT_EQ(b[7], "too_few_points");
  for (size_t i : {1, 2, 3, 4, 5, 6, 8, 9, 10, 11, 12, 13, 14}) {
    EXPECT_EQ(b[i], "") << h[i];
  }
  // Unmeasured extras of the good tree are empty too (no cameras, no back
  // side diameter).
  for (size_t i = 0; i < h.size(); ++i) {
    if (h[i] == "observed_canopy_share" || h[i] == "top_observed" ||
        h[i] == "trunk_diameter_back_m") {
      EXPECT_EQ(a[i], "") << h[i];
    }
    if (h[i] == "trunk_diameter_front_m") {
      EXPECT_EQ(a[i], "0.064");
    }
  }
}

TEST(ExportTest, JsonAndFilesAreWritten) {
  PointCloud cloud;
  const RowMeasurement row = MeasureTwoTrees(&cloud);
  test::TempDir dir("morph_export");
  const auto files = WriteMorphologyOutputs(dir / "out", cloud, row);
  EXPECT_EQ(files.size(), 5u);  // csv, json, 2 meshes of T-01, cloud
  const auto json =
      nlohmann::json::parse(ReadFileToString(dir / "out/measurements.json"));
  ASSERT_EQ(json["trees"].size(), 2u);
  EXPECT_EQ(json["trees"][0]["status"], "ok");
  EXPECT_TRUE(json["trees"][1]["tree_height_m"].is_null());
  EXPECT_EQ(json["trees"][1]["status"], "too_few_points");
  EXPECT_GT(json["trees"][0]["details"]["volume_vs_alpha_radius"].size(), 10u);
  EXPECT_NEAR(json["trees"][0]["canopy_volume_alpha_m3"].get<double>(),
              *row.trees[0].canopy_volume_alpha_m3, 1e-12);
  // Meshes: outward, closed, same volume as reported (float storage).
  const TriangleMesh alpha = ReadMeshPly(dir / "out/trees/T-01_alpha.ply");
  EXPECT_NEAR(alpha.SignedVolume(), *row.trees[0].canopy_volume_alpha_m3, 1e-4);
  const TriangleMesh hull = ReadMeshPly(dir / "out/trees/T-01_hull.ply");
  EXPECT_NEAR(hull.SignedVolume(), *row.trees[0].canopy_volume_convex_hull_m3,
              1e-4);
  EXPECT_FALSE(std::filesystem::exists(dir / "out/trees/T-02_alpha.ply"));
  // The cloud round-trips with colours.
  const PointCloud back = ReadPointCloudPly(dir / "out/merged_cloud.ply");
  ASSERT_EQ(back.size(), cloud.size());
  EXPECT_NEAR((back.positions[7] - cloud.positions[7]).norm(), 0, 1e-6);
  EXPECT_EQ(back.colors[7][1], 200);
}

TEST(ExportTest, PlyReaderAcceptsAsciiAndRejectsBadFiles) {
  test::TempDir dir("morph_ply");
  WriteStringAtomically(
      dir / "a.ply",
      "ply\nformat ascii 1.0\nelement vertex 2\n"
      "property double x\nproperty double y\nproperty double z\n"
      "property uchar red\nproperty uchar green\nproperty uchar blue\n"
      "property int side\nend_header\n"
      "1 2 3 255 0 0 0\n4 5 6 0 255 0 1\n");
  const PointCloud c = ReadPointCloudPly(dir / "a.ply");
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c.positions[1], Eigen::Vector3d(4, 5, 6));
  EXPECT_EQ(c.colors[0][0], 255);
  EXPECT_EQ(c.sides[1], 1);
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"notply.ply", "hello\n"},
      {"bigendian.ply",
       "ply\nformat binary_big_endian 1.0\nelement vertex 1\n"
       "property float x\nend_header\n"},
      {"noxyz.ply",
       "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
       "end_header\n1\n"},
      {"short.ply",
       "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
       "property float y\nproperty float z\nend_header\n1 2 3\n"},
      {"truncated_bin.ply",
       "ply\nformat binary_little_endian 1.0\nelement vertex 2\n"
       "property float x\nproperty float y\nproperty float z\n"
       "end_header\nabcdefgh"},
      {"noheaderend.ply", "ply\nformat ascii 1.0\nelement vertex 1\n"},
      {"nan.ply",
       "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
       "property float y\nproperty float z\nend_header\nnan 1 2\n"},
  };
  for (const auto& [name, text] : bad) {
    WriteStringAtomically(dir / name, text);
    try {
      ReadPointCloudPly(dir / name);
      ADD_FAILURE() << name << " accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos)
          << e.what();
    }
  }
  EXPECT_THROW(ReadPointCloudPly(dir / "missing.ply"), InputError);
}

}  // namespace
}  // namespace treemorph
