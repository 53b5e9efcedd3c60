#pragma once

// PCD point clouds (PCL's format, v0.6 / v0.7) for the LiDAR trunk slices of
// docs/row-format.md: the x, y, z fields (float32, or float64)
// in metres, from DATA ascii, binary or binary_compressed (LZF) files; other
// fields (intensity, rgb, ...) are skipped.

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

namespace treemorph {

struct PcdCloud {
  std::vector<Eigen::Vector3d> points;  // finite points only, file order
  int num_non_finite = 0;               // points dropped (NaN / inf)
};

// Throws InputError naming the file for: a missing file, a malformed header
// (missing or inconsistent FIELDS / SIZE / TYPE / COUNT / WIDTH / HEIGHT /
// POINTS / DATA, no x, y or z float field), truncated data, or an unknown
// DATA kind.
PcdCloud ReadPcd(const std::string& path);

enum class PcdDataFormat { kAscii, kBinary, kBinaryCompressed };
// Writes x y z float32 (atomic). binary_compressed is written as valid LZF
// made of literal runs only (no compression), which every reader accepts.
void WritePcd(const std::string& path,
              const std::vector<Eigen::Vector3d>& points,
              PcdDataFormat format = PcdDataFormat::kBinary);

// LZF decompression as used by PCD's binary_compressed; throws
// std::runtime_error on corrupt input or a size other than expected_size.
std::vector<unsigned char> LzfDecompress(const unsigned char* data, size_t size,
                                         size_t expected_size);

// A folder of LiDAR trunk slices with ground_truth.csv (tree_id,dbh_m).
struct LidarSlice {
  std::string tree_id;
  std::string pcd_path;  // absolute
  double dbh_m = 0;      // diameter at breast height, metres
  int line = 0;          // line of ground_truth.csv
};

// Reads DIR/ground_truth.csv and finds each tree's PCD in DIR: the file whose
// stem is `<tree_id>`, `tree_<tree_id>` or starts with `tree_<tree_id>_`
// (e.g. tree_12_main_trunk.pcd). Throws InputError naming the file and line
// for a malformed CSV, a tree without a PCD, or a tree matching two PCDs.
// The PCDs are not read.
std::vector<LidarSlice> LoadLidarSlices(const std::string& dir);

}  // namespace treemorph
