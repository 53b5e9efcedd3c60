#include "colmap_ext/pcd_io.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <map>
#include <random>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {
namespace fs = std::filesystem;
using test::ExpectInputError;

std::vector<Eigen::Vector3d> RandomFloatPoints(int n) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-20.f, 20.f);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < n; ++i) pts.emplace_back(u(rng), u(rng), u(rng));
  return pts;
}

TEST(Pcd, RoundTripAllFormats) {
  test::TempDir dir;
  const auto pts = RandomFloatPoints(1000);  // exactly representable floats
  for (const auto format : {PcdDataFormat::kAscii, PcdDataFormat::kBinary,
                            PcdDataFormat::kBinaryCompressed}) {
    const std::string path = dir / "c.pcd";
    WritePcd(path, pts, format);
    const PcdCloud cloud = ReadPcd(path);
    ASSERT_EQ(cloud.points.size(), pts.size());
    EXPECT_EQ(cloud.num_non_finite, 0);
    for (size_t i = 0; i < pts.size(); ++i) {
      ASSERT_EQ(cloud.points[i], pts[i])
          << i << " format " << static_cast<int>(format);
    }
  }
}

TEST(Pcd, LzfBackReferences) {
  // "abc" literal, then a back reference of length 6 at distance 3
  // (ctrl = (6 - 2) << 5 | 0, offset byte 2): "abcabcabc".
  const unsigned char data[] = {2, 'a', 'b', 'c', (4 << 5), 2};
  const auto out = LzfDecompress(data, sizeof(data), 9);
  EXPECT_EQ(std::string(out.begin(), out.end()), "abcabcabc");
  // Long reference: length 7 + 3 + 2 = 12 at distance 1 -> 13 'x'.
  const unsigned char longref[] = {0, 'x', (7 << 5), 3, 0};
  const auto out2 = LzfDecompress(longref, sizeof(longref), 13);
  EXPECT_EQ(std::string(out2.begin(), out2.end()), std::string(13, 'x'));
  EXPECT_THROW(LzfDecompress(data, sizeof(data), 10), std::runtime_error);
  const unsigned char bad[] = {0, 'a', (1 << 5), 5};  // distance 6 > 1
  EXPECT_THROW(LzfDecompress(bad, sizeof(bad), 4), std::runtime_error);
}

TEST(Pcd, AsciiWithExtraFieldsAndNan) {
  test::TempDir dir;
  const std::string path = dir / "a.pcd";
  WriteStringAtomically(path,
                        "# comment\nVERSION .7\nFIELDS intensity x y z rgb\n"
                        "SIZE 2 4 4 8 4\nTYPE U F F F F\nCOUNT 1 1 1 1 1\n"
                        "WIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n"
                        "POINTS 3\nDATA ascii\n"
                        "7 1.5 -2 3 0\n8 nan nan nan 0\n\n9 0.25 0.5 1e-3 0\n");
  const PcdCloud c = ReadPcd(path);
  ASSERT_EQ(c.points.size(), 2u);
  EXPECT_EQ(c.num_non_finite, 1);
  EXPECT_EQ(c.points[0], Eigen::Vector3d(1.5, -2, 3));
  EXPECT_EQ(c.points[1], Eigen::Vector3d(0.25, 0.5, 1e-3));
}

TEST(Pcd, RejectsMalformedFiles) {
  test::TempDir dir;
  const std::string path = dir / "bad.pcd";
  const std::string ok_header =
      "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
      "WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA binary\n";
  auto expect = [&](const std::string& contents, const std::string& needle) {
    WriteStringAtomically(path, contents);
    ExpectInputError([&] { ReadPcd(path); }, {path, needle});
  };
  expect(
      "VERSION 0.7\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nPOINTS 2\n"
      "DATA binary\n",
      "no FIELDS");
  expect(
      "FIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 2\nPOINTS 2\n"
      "DATA binary\n",
      "same number of entries");
  expect("FIELDS x y\nSIZE 4 4\nTYPE F F\nWIDTH 2\nPOINTS 2\nDATA binary\n",
         "no field z");
  expect(
      "FIELDS x y z\nSIZE 4 4 4\nTYPE F F I\nWIDTH 2\nPOINTS 2\n"
      "DATA binary\n",
      "field z must be a float");
  expect(
      "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nPOINTS 3\n"
      "DATA binary\n",
      "POINTS 3 != WIDTH * HEIGHT");
  expect(
      "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH two\nPOINTS 2\n"
      "DATA binary\n",
      "WIDTH");
  expect("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nPOINTS 2\n",
         "no DATA line");
  expect(
      "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nPOINTS 2\n"
      "DATA lzma\n",
      "unknown PCD DATA");
  expect(ok_header + std::string(20, '\0'), "truncated binary");
  expect(
      "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nPOINTS 2\n"
      "DATA ascii\n1 2 3\n",
      "truncated ASCII");
  expect(
      "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\n"
      "DATA ascii\n1 2\n",
      "has 2 values");
  expect(
      "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\n"
      "DATA binary_compressed\n\x05\0\0\0\x0c\0\0\0\x0b" +
          std::string(4, 'a'),
      "compressed PCD data");
  expect("hello world\n", "malformed PCD header");
  ExpectInputError([&] { ReadPcd(dir / "none.pcd"); },
                   {"none.pcd", "does not exist"});
}

TEST(LidarSlices, MatchesFilesToTrees) {
  test::TempDir dir;
  const auto pts = RandomFloatPoints(5);
  for (const char* name : {"tree_12_main_trunk", "tree_123_main_trunk", "7"}) {
    WritePcd(dir / (std::string(name) + ".pcd"), pts);
  }
  WriteStringAtomically(dir / "ground_truth.csv",
                        "tree_id,dbh_m\r\n12,0.315\r\n123,0.376\r\n7,0.2\r\n");
  const auto slices = LoadLidarSlices(dir.path());
  ASSERT_EQ(slices.size(), 3u);
  EXPECT_EQ(fs::path(slices[0].pcd_path).filename(), "tree_12_main_trunk.pcd");
  EXPECT_EQ(fs::path(slices[1].pcd_path).filename(), "tree_123_main_trunk.pcd");
  EXPECT_EQ(slices[2].dbh_m, 0.2);
  EXPECT_EQ(slices[2].line, 4);

  const std::string gt = dir / "ground_truth.csv";
  WriteStringAtomically(gt, "tree_id,dbh_m\n12,0.315\n99,0.3\n");
  ExpectInputError([&] { LoadLidarSlices(dir.path()); },
                   {gt, "line 3", "no PCD for tree \"99\""});
  WriteStringAtomically(gt, "tree_id,dbh_m\n12,abc\n");
  ExpectInputError([&] { LoadLidarSlices(dir.path()); },
                   {gt, "line 2", "not a number"});
  WriteStringAtomically(gt, "tree,dbh\n12,0.3\n");
  ExpectInputError([&] { LoadLidarSlices(dir.path()); }, {gt, "header"});
}

TEST(LidarSlices, RealTreescopeSlices) {
  const auto real = test::RealDataDir();
  if (!real) GTEST_SKIP() << "no ../shared/data/real (real data not present)";
  const std::string dir = *real + "/treescope-dbh-train";
  if (!fs::is_directory(dir)) GTEST_SKIP() << dir << " not present";
  const auto slices = LoadLidarSlices(dir);
  ASSERT_EQ(slices.size(), 16u);
  // Point counts and DBH from the dataset's README.
  const std::map<std::string, std::pair<size_t, double>> expected = {
      {"3", {10217, 0.257}},  {"8", {16221, 0.384}},  {"12", {13779, 0.315}},
      {"23", {7968, 0.269}},  {"43", {18897, 0.399}}, {"123", {10287, 0.376}},
      {"127", {10987, 0.325}}};
  int checked = 0;
  for (const auto& s : slices) {
    const PcdCloud cloud = ReadPcd(s.pcd_path);
    EXPECT_EQ(cloud.num_non_finite, 0);
    double zmin = 1e9, zmax = -1e9;
    Eigen::Vector2d lo(1e9, 1e9), hi(-1e9, -1e9);
    for (const auto& p : cloud.points) {
      zmin = std::min(zmin, p.z());
      zmax = std::max(zmax, p.z());
      lo = lo.cwiseMin(p.head<2>());
      hi = hi.cwiseMax(p.head<2>());
    }
    // Slices span z = 1.10-1.50 m; the horizontal extent is about one
    // diameter (a noisy shell, sometimes one side missing).
    EXPECT_GE(zmin, 1.09) << s.tree_id;
    EXPECT_LE(zmax, 1.51) << s.tree_id;
    const double extent = (hi - lo).maxCoeff();
    EXPECT_GT(extent, 0.5 * s.dbh_m) << s.tree_id;
    EXPECT_LT(extent, 2.0 * s.dbh_m) << s.tree_id;
    const auto it = expected.find(s.tree_id);
    if (it != expected.end()) {
      EXPECT_EQ(cloud.points.size(), it->second.first) << s.tree_id;
      EXPECT_EQ(s.dbh_m, it->second.second) << s.tree_id;
      ++checked;
    }
  }
  EXPECT_EQ(checked, 7);
}

}  // namespace
}  // namespace treemorph

namespace treemorph {
namespace {

// Fuzzing findings (fuzz/corpus/pcd/regress_*): header counts that overflow
// (WIDTH * HEIGHT, POINTS * point size), that reserve more than the file
// holds, an LZF size no data could expand to; each one is an InputError
// before any large allocation.
TEST(Pcd, FuzzRegressionInputsAreRefused) {
  const auto inputs = test::FuzzRegressionInputs("pcd");
  ASSERT_GE(inputs.size(), 4u);
  for (const std::string& path : inputs) {
    SCOPED_TRACE(path);
    test::ExpectInputErrorAt(path, [&] { ReadPcd(path); }, {});
  }
}

}  // namespace
}  // namespace treemorph
