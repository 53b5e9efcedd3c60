#include "colmap_ext/trunk_frame_set.h"

#include <algorithm>
#include <filesystem>
#include <set>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/csv_util.h"
#include "colmap_ext/error.h"

namespace treemorph {
namespace fs = std::filesystem;

std::vector<TrunkGroundTruth> ParseTrunkGroundTruthCsv(
    const std::string& text, const std::string& path) {
  const auto rows = csv_util::ParseCsv(text, path);
  if (rows.empty()) {
    throw InputError(path,
                     "empty file (expected header "
                     "frame,tree_id,diameter_m)");
  }
  const csv_util::CsvRow& header = rows[0];
  const int i_frame = csv_util::ColumnIndex(header, "frame");
  const int i_tree = csv_util::ColumnIndex(header, "tree_id");
  const int i_diameter = csv_util::ColumnIndex(header, "diameter_m");
  if (i_frame < 0 || i_tree < 0 || i_diameter < 0) {
    throw InputError(path, "line " + std::to_string(header.line) +
                               ": header must name the columns frame, "
                               "tree_id and diameter_m");
  }
  const size_t needed =
      static_cast<size_t>(std::max({i_frame, i_tree, i_diameter})) + 1;
  std::vector<TrunkGroundTruth> out;
  std::set<std::string> frames;
  for (size_t r = 1; r < rows.size(); ++r) {
    const auto& row = rows[r];
    const std::string where = "line " + std::to_string(row.line);
    if (row.fields.size() < needed) {
      throw InputError(path, where + ": expected " + std::to_string(needed) +
                                 " fields, got " +
                                 std::to_string(row.fields.size()));
    }
    TrunkGroundTruth gt;
    gt.line = row.line;
    gt.frame = row.fields[i_frame];
    gt.tree_id = row.fields[i_tree];
    if (gt.frame.empty()) throw InputError(path, where + ": empty frame");
    if (!IsValidTreeId(gt.tree_id)) {
      throw InputError(path,
                       where + ": invalid tree id \"" + gt.tree_id + "\"");
    }
    gt.diameter_m = csv_util::ParseNumber(row.fields[i_diameter], path,
                                          row.line, "diameter_m");
    if (!(gt.diameter_m > 0)) {
      throw InputError(path, where + ": diameter_m must be positive");
    }
    if (!frames.insert(gt.frame).second) {
      throw InputError(path,
                       where + ": frame \"" + gt.frame + "\" is listed twice");
    }
    out.push_back(std::move(gt));
  }
  return out;
}

TrunkFrameSet TrunkFrameSet::Load(const std::string& set_dir,
                                  const RowLoadOptions& options) {
  options.Check();
  TrunkFrameSet set;
  const fs::path root = fs::absolute(set_dir).lexically_normal();
  set.root_ = root.string();
  if (!fs::is_directory(root)) {
    throw InputError(set.root_, "trunk frame set folder does not exist");
  }
  const fs::path rig_path = root / "rig.json";
  if (!fs::is_regular_file(rig_path)) {
    throw InputError(rig_path.string(),
                     "file does not exist (a trunk frame "
                     "set needs rig.json)");
  }
  set.rig_ = ReadRig(rig_path.string());
  set.frames_ = ListFrames(set.root_, set.rig_, options);

  const fs::path gt_path = root / "ground_truth.csv";
  if (fs::exists(gt_path)) {
    set.has_ground_truth_ = true;
    set.ground_truth_ = ParseTrunkGroundTruthCsv(
        ReadFileToString(gt_path.string()), gt_path.string());
    std::map<std::string, const Frame*> by_stem;
    for (const auto& f : set.frames_) by_stem[f.stem] = &f;
    for (size_t i = 0; i < set.ground_truth_.size(); ++i) {
      const TrunkGroundTruth& gt = set.ground_truth_[i];
      const std::string where = "line " + std::to_string(gt.line);
      const auto it = by_stem.find(gt.frame);
      if (it == by_stem.end()) {
        throw InputError(gt_path.string(), where + ": frame \"" + gt.frame +
                                               "\" is not in " +
                                               (root / "color").string());
      }
      if (!it->second->annotation_path.empty()) {
        const auto ann = set.ReadAnnotation(*it->second);
        const auto trunks = ann->ShapesOfKind(AnnotationKind::kTrunk);
        bool found = trunks.empty();
        for (const auto* s : trunks) found = found || s->tree_id == gt.tree_id;
        if (!found) {
          throw InputError(gt_path.string(),
                           where + ": tree id \"" + gt.tree_id +
                               "\" does not match the trunk label \"" +
                               trunks[0]->label + "\" of " +
                               it->second->annotation_path);
        }
      }
      set.ground_truth_index_[gt.frame] = i;
    }
  }
  return set;
}

const TrunkGroundTruth* TrunkFrameSet::FindGroundTruth(
    const std::string& stem) const {
  const auto it = ground_truth_index_.find(stem);
  return it == ground_truth_index_.end() ? nullptr : &ground_truth_[it->second];
}

cv::Mat TrunkFrameSet::ReadColor(const Frame& frame) const {
  return ReadColorImage(frame.color_path,
                        cv::Size(rig_.color.width, rig_.color.height));
}

cv::Mat TrunkFrameSet::ReadDepthMetres(const Frame& frame) const {
  if (frame.depth_path.empty()) {
    throw InputError(frame.color_path, "colour frame has no depth frame");
  }
  return ReadDepthPng(frame.depth_path, rig_.depth_scale,
                      cv::Size(rig_.color.width, rig_.color.height));
}

std::optional<LabelMeFile> TrunkFrameSet::ReadAnnotation(
    const Frame& frame) const {
  if (frame.annotation_path.empty()) return std::nullopt;
  return ReadAnnotationForImage(frame.annotation_path, rig_.color.width,
                                rig_.color.height);
}

}  // namespace treemorph
