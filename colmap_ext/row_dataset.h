#pragma once

// The row dataset of docs/row-format.md:
//   ROW/rig.json, ROW/{front,back}/{color,depth,annotations}/, and an
//   optional ROW/ground_truth.json.
// The loader lists and validates the frames up front (names, pairing, sizes
// on first load); pixels are read on demand so that a 1000-frame side does
// not sit in memory.

#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/ground_truth.h"
#include "colmap_ext/labelme.h"
#include "colmap_ext/rig.h"

namespace treemorph {

enum class Side { kFront, kBack };
const char* SideName(Side side);  // "front" / "back"
// Throws std::invalid_argument for anything but "front" / "back".
Side ParseSide(const std::string& name);

struct Frame {
  std::string stem;             // "000123"
  std::string color_path;       // absolute
  std::string depth_path;       // empty when the frame has no depth
  std::string annotation_path;  // empty when not annotated
};

struct RowLoadOptions {
  // A colour frame without a depth frame (or the reverse) is an error unless
  // this is set; then the frame is used for SfM only.
  bool allow_missing_depth = false;
  // Annotation folders other than SIDE/annotations (e.g. the automatic
  // path's WS/SIDE/annotations_auto); empty = SIDE/annotations. ListFrames
  // uses `annotation_dir`; RowDataset::Load sets it per side from the two
  // per-side fields. A folder given here must exist.
  std::string annotation_dir;
  std::string front_annotation_dir, back_annotation_dir;
  void Check() const {}
};

class RowDataset {
 public:
  // Lists and validates ROW. Throws InputError naming the file for: missing
  // rig.json / side folder, a malformed rig, a colour frame without depth
  // (unless allowed), a depth frame without colour, annotation files that do
  // not parse, a malformed ground_truth.json.
  static RowDataset Load(const std::string& row_dir,
                         const RowLoadOptions& options = {});

  const std::string& root() const { return root_; }
  const Rig& rig() const { return rig_; }
  const std::vector<Frame>& frames(Side side) const;
  const std::optional<GroundTruth>& ground_truth() const {
    return ground_truth_;
  }
  std::string SideDir(Side side) const;

  // 8-bit BGR colour image (cv::Mat CV_8UC3). Throws InputError on an
  // unreadable file or a size other than rig.color's.
  cv::Mat ReadColor(const Frame& frame) const;
  // Depth in metres (CV_32F, 0 = no measurement), registered to colour.
  // Throws InputError for a missing file, a non-16-bit PNG, or a size other
  // than the colour frame's.
  cv::Mat ReadDepthMetres(const Frame& frame) const;
  // Parsed annotation (validated against the colour image size).
  std::optional<LabelMeFile> ReadAnnotation(const Frame& frame) const;

 private:
  std::string root_;
  Rig rig_;
  std::vector<Frame> front_, back_;
  std::optional<GroundTruth> ground_truth_;
};

// Reads a 16-bit depth PNG into metres (CV_32F). Throws InputError naming the
// file if it is missing, unreadable, not single-channel 16-bit, or (when
// expected_size is non-empty) of another size.
cv::Mat ReadDepthPng(const std::string& path, double depth_scale,
                     cv::Size expected_size = cv::Size());
// Writes depth in metres as a 16-bit PNG quantised to depth_scale
// (round to nearest; values <= 0, non-finite or beyond 65535 units -> 0).
void WriteDepthPng(const std::string& path, const cv::Mat& depth_m,
                   double depth_scale);
// Writes an 8-bit BGR image atomically (PNG or JPEG by extension).
void WriteColorImage(const std::string& path, const cv::Mat& bgr);

// Reads an 8-bit colour image (PNG or JPEG; 1, 3 or 4 channels) as BGR
// (CV_8UC3). Throws InputError naming the file if it is missing, unreadable,
// not 8-bit, or (when expected_size is non-empty) of another size.
cv::Mat ReadColorImage(const std::string& path,
                       cv::Size expected_size = cv::Size());

// Image size and format read from a PNG or JPEG header only (no decoding).
struct ImageHeader {
  cv::Size size;
  int bit_depth = 0;  // bits per channel sample
  int channels = 0;
  bool is_png = false;
};
// Throws InputError naming the file if it is missing or not a PNG / JPEG.
ImageHeader ReadImageHeader(const std::string& path);

// Lists and validates the frames of one folder holding color/, depth/ and
// optionally annotations/ (a side of a row, or a trunk frame set): pairs
// frames by stem, sorted by name; checks every colour and depth header
// (8-bit colour of rig.color's size, 16-bit single-channel depth of the same
// size) and parses every annotation (image size = rig.color's). Throws
// InputError naming the offending file.
std::vector<Frame> ListFrames(const std::string& dir, const Rig& rig,
                              const RowLoadOptions& options = {});

// Reads and validates a LabelMe file whose image must be width x height.
LabelMeFile ReadAnnotationForImage(const std::string& path, int width,
                                   int height);

// Back-projection of a depth pixel (OpenCV convention) with depth z (metres
// along the optical axis) to a 3D point in the colour camera frame.
Eigen::Vector3d BackProjectDepthPixel(const CameraIntrinsics& color,
                                      const Eigen::Vector2d& uv, double z);
// Projection of a world point into a frame with pose world_from_camera;
// false when the point is behind the camera or outside the image.
bool ProjectWorldPoint(const CameraIntrinsics& camera,
                       const Rigid3d& world_from_camera,
                       const Eigen::Vector3d& x_world, Eigen::Vector2d* uv);

}  // namespace treemorph
