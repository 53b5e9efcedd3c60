#pragma once

// Trunk frame sets of docs/row-format.md: single RGB-D frames
// (no trajectory), one "trunk:<tree_id>" polygon per frame, and optional
// caliper values:
//   SET/rig.json, SET/color/NNN.png, SET/depth/NNN.png,
//   SET/annotations/NNN.json, SET/ground_truth.csv (frame,tree_id,diameter_m)

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/row_dataset.h"

namespace treemorph {

// One line of ground_truth.csv.
struct TrunkGroundTruth {
  std::string frame;  // file stem
  std::string tree_id;
  double diameter_m = 0;  // caliper value, metres
  int line = 0;           // 1-based line number in the file
};

// Parses ground_truth.csv: header "frame,tree_id,diameter_m" (column order
// free, extra columns ignored), one row per frame. Throws InputError naming
// the file and the line for: missing or incomplete header, a row with too
// few fields, an invalid tree id, a diameter that is not a positive number,
// a frame listed twice. Blank lines are skipped; CRLF is accepted.
std::vector<TrunkGroundTruth> ParseTrunkGroundTruthCsv(const std::string& text,
                                                       const std::string& path);

class TrunkFrameSet {
 public:
  // Lists and validates SET (see ListFrames in row_dataset.h for the frame
  // checks; depth is required unless options.allow_missing_depth). When
  // ground_truth.csv exists its frames must exist and, for annotated frames,
  // its tree id must match the frame's trunk polygon label. Throws InputError
  // naming the file.
  static TrunkFrameSet Load(const std::string& set_dir,
                            const RowLoadOptions& options = {});

  const std::string& root() const { return root_; }
  const Rig& rig() const { return rig_; }
  const std::vector<Frame>& frames() const { return frames_; }
  // Empty when the set has no ground_truth.csv.
  const std::vector<TrunkGroundTruth>& ground_truth() const {
    return ground_truth_;
  }
  bool has_ground_truth() const { return has_ground_truth_; }
  // nullptr when the frame has no ground-truth row.
  const TrunkGroundTruth* FindGroundTruth(const std::string& stem) const;

  cv::Mat ReadColor(const Frame& frame) const;        // CV_8UC3 BGR
  cv::Mat ReadDepthMetres(const Frame& frame) const;  // CV_32F, 0 = none
  std::optional<LabelMeFile> ReadAnnotation(const Frame& frame) const;

 private:
  std::string root_;
  Rig rig_;
  std::vector<Frame> frames_;
  std::vector<TrunkGroundTruth> ground_truth_;
  std::map<std::string, size_t> ground_truth_index_;
  bool has_ground_truth_ = false;
};

}  // namespace treemorph
