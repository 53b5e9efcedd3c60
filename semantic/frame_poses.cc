#include "semantic/frame_poses.h"

#include <filesystem>
#include <unordered_map>

#include "colmap_ext/error.h"

namespace treemorph {

std::vector<std::optional<Rigid3d>> FramePosesFromModel(
    const std::vector<Frame>& frames, const Reconstruction& model,
    const std::string& model_path) {
  std::unordered_map<std::string, const ModelImage*> by_stem;
  for (const ModelImage& image : model.images) {
    const std::string stem = std::filesystem::path(image.name).stem().string();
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

}  // namespace treemorph
