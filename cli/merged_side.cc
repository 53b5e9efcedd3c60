#include "cli/merged_side.h"

#include <algorithm>
#include <map>
#include <utility>

#include "colmap_ext/error.h"

namespace treemorph::cli {

namespace fs = std::filesystem;

cv::Mat MergedSide::Depth(size_t i, size_t* raw_fallback) const {
  const Frame& frame = *frames[i];
  const fs::path refined = refined_dir / (frame.stem + ".png");
  if (use_refined && fs::exists(refined)) {
    return ReadDepthPng(refined.string(), row->rig().depth_scale,
                        cv::Size(row->rig().color.width, row->rig().color.height));
  }
  if (frame.depth_path.empty()) return cv::Mat();
  if (use_refined && raw_fallback) ++*raw_fallback;
  return row->ReadDepthMetres(frame);
}

MergedSide LoadMergedSide(const RowDataset& row, Side side,
                          const Reconstruction& merged,
                          const std::string& model_path,
                          const std::string& workspace,
                          const std::string& depth_subdir) {
  MergedSide s;
  s.side = side;
  s.row = &row;
  const std::string name = SideName(side);
  std::map<std::string, const Frame*> by_stem;
  for (const Frame& f : row.frames(side)) by_stem[f.stem] = &f;
  std::vector<std::pair<const Frame*, const ModelImage*>> registered;
  for (const ModelImage& image : merged.images) {
    const fs::path p(image.name);
    if (p.parent_path().string() != name) continue;
    const auto it = by_stem.find(p.stem().string());
    RequireInput(
        it != by_stem.end(), model_path,
        "image '" + image.name + "' is not a frame of " + row.SideDir(side));
    registered.emplace_back(it->second, &image);
  }
  std::sort(registered.begin(), registered.end(),
            [](const auto& a, const auto& b) {
              return a.first->stem < b.first->stem;
            });
  for (const auto& [frame, image] : registered) {
    s.frames.push_back(frame);
    s.cam_from_worlds.push_back(image->cam_from_world);
  }
  s.refined_dir = fs::path(workspace) / name / depth_subdir;
  s.use_refined = !depth_subdir.empty() && fs::is_directory(s.refined_dir);
  return s;
}

}  // namespace treemorph::cli
