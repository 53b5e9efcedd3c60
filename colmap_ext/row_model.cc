#include "colmap_ext/row_model.h"

#include <algorithm>
#include <map>
#include <unordered_map>
#include <utility>

#include "colmap_ext/error.h"

namespace treemorph {

namespace fs = std::filesystem;

std::vector<std::optional<Rigid3d>> FramePosesFromModel(
    const std::vector<Frame>& frames, const Reconstruction& model,
    const std::string& model_path) {
  std::unordered_map<std::string, const ModelImage*> by_stem;
  for (const ModelImage& image : model.images) {
    const std::string stem = fs::path(image.name).stem().string();
    if (!by_stem.emplace(stem, &image).second) {
      throw InputError(model_path, "two images share the file stem \"" + stem +
                                       "\" (" + by_stem[stem]->name + ", " +
                                       image.name + ")");
    }
  }
  std::vector<std::optional<Rigid3d>> poses(frames.size());
  for (size_t i = 0; i < frames.size(); ++i) {
    const auto it = by_stem.find(frames[i].stem);
    if (it != by_stem.end()) poses[i] = it->second->cam_from_world.Inverse();
  }
  return poses;
}

void RequireImagesAreFramesOfSide(const RowDataset& row, Side side,
                                  const Reconstruction& model,
                                  const std::string& model_path) {
  std::unordered_map<std::string, bool> stems;
  for (const Frame& f : row.frames(side)) stems[f.stem] = true;
  size_t unknown = 0;
  std::string example;
  for (const ModelImage& im : model.images) {
    if (!stems.count(fs::path(im.name).stem().string())) {
      if (unknown++ == 0) example = im.name;
    }
  }
  if (unknown > 0) {
    throw InputError(model_path, std::to_string(unknown) + " of " +
                                     std::to_string(model.images.size()) +
                                     " model images are not frames of " +
                                     row.SideDir(side) + " (e.g. \"" +
                                     example + "\"): wrong side or row?");
  }
}

DepthProvider RowDepthProvider(const RowDataset& row, Side side,
                               size_t* num_unknown) {
  auto frames = std::make_shared<std::map<std::string, const Frame*>>();
  for (const Frame& f : row.frames(side)) {
    (*frames)[fs::path(f.color_path).filename().string()] = &f;
  }
  return [&row, frames, num_unknown](const ModelImage& image) -> cv::Mat {
    const auto it = frames->find(fs::path(image.name).filename().string());
    if (it == frames->end()) {
      if (num_unknown) ++*num_unknown;
      return cv::Mat();
    }
    if (it->second->depth_path.empty()) return cv::Mat();
    return row.ReadDepthMetres(*it->second);
  };
}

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

}  // namespace treemorph
