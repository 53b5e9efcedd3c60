// SideExtractionInputFromRow (semantic/side_extraction.h): a side of a row
// dataset and its metric model as the input of ExtractSideSemantics.

#include <filesystem>
#include <unordered_map>

#include "colmap_ext/error.h"
#include "colmap_ext/row_model.h"
#include "semantic/side_extraction.h"

namespace treemorph {

namespace fs = std::filesystem;

SideExtractionInput SideExtractionInputFromRow(const RowDataset& row,
                                               Side side,
                                               const Reconstruction& model,
                                               const std::string& model_path,
                                               const std::string& depth_path) {
  RequireImagesAreFramesOfSide(row, side, model, model_path);
  const std::vector<Frame>& frames = row.frames(side);
  const std::vector<std::optional<Rigid3d>> poses =
      FramePosesFromModel(frames, model, model_path);
  std::unordered_map<std::string, std::string> name_of_stem;
  for (const ModelImage& im : model.images) {
    name_of_stem[fs::path(im.name).stem().string()] = im.name;
  }
  if (!depth_path.empty() && !fs::is_directory(depth_path)) {
    throw InputError(depth_path, "depth folder not found");
  }
  SideExtractionInput in;
  in.side = SideName(side);
  in.camera = row.rig().color;
  for (size_t i = 0; i < frames.size(); ++i) {
    SideFrame f;
    f.stem = frames[i].stem;
    if (poses[i]) {
      f.world_from_camera = poses[i];
      f.image_name = name_of_stem[f.stem];
    }
    f.annotation = row.ReadAnnotation(frames[i]);
    in.frames.push_back(std::move(f));
  }
  const Frame* frame_data = frames.data();
  in.load_depth = [&row, frame_data, depth_path](size_t i) -> cv::Mat {
    const Frame& frame = frame_data[i];
    const Rig& rig = row.rig();
    if (!depth_path.empty()) {
      return ReadDepthPng((fs::path(depth_path) / (frame.stem + ".png")).string(),
                          rig.depth_scale,
                          cv::Size(rig.color.width, rig.color.height));
    }
    if (frame.depth_path.empty()) {
      throw InputError(frame.color_path, "annotated frame has no depth");
    }
    return row.ReadDepthMetres(frame);
  };
  in.load_color = [&row, frame_data](size_t i) {
    return row.ReadColor(frame_data[i]);
  };
  return in;
}

}  // namespace treemorph
