// treemorph gt_model --row_path ROW --side front|back --output DIR
//                    [--output_type BIN|TXT]
//
// A COLMAP 3.8 model of the ground-truth camera poses of one side
// (ROW/ground_truth.json "cameras"): one camera with the rig's colour
// intrinsics (converted to COLMAP's pixel convention), one image per frame
// with a ground-truth pose, named like the colour file ("000123.png"), no 3D
// points. It stands in for WORKSPACE/SIDE/metric when a stage is to be
// measured without the errors of SfM (e.g. extract_semantics on a synthetic
// row). Frames without a ground-truth pose are left out and counted.

#include <filesystem>
#include <iostream>
#include <map>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/error.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/row_dataset.h"

namespace treemorph::cli {
namespace {
namespace fs = std::filesystem;

int RunGtModel(int argc, char** argv) {
  return RunGuarded("gt_model", [&] {
    std::string row_path, side_name, output_path, output_type = "BIN";
    RowLoadOptions load;
    load.allow_missing_depth = true;
    Options options("gt_model",
                    "Writes a COLMAP model of one side's ground-truth camera "
                    "poses with the rig's colour intrinsics (no points).");
    options.AddRowOptions(&row_path, &load);
    options.AddRequired("side", &side_name, "front or back");
    options.AddRequired("output", &output_path, "model folder to write");
    options.Add("output_type", &output_type, "BIN or TXT");
    if (!options.Parse(argc, argv)) return 0;
    const Side side = ParseSide(side_name);
    if (output_type != "BIN" && output_type != "TXT") {
      throw std::invalid_argument("--output_type must be BIN or TXT");
    }
    const RowDataset row = RowDataset::Load(row_path, load);
    const std::string gt_path = row.root() + "/ground_truth.json";
    if (!row.ground_truth()) {
      throw InputError(gt_path, "missing: the row has no ground truth");
    }
    const auto it = row.ground_truth()->cameras.find(SideName(side));
    if (it == row.ground_truth()->cameras.end() || it->second.empty()) {
      throw InputError(gt_path, std::string("no camera poses for side \"") +
                                    SideName(side) + "\"");
    }
    std::map<std::string, Rigid3d> pose_of;
    for (const GroundTruthCamera& c : it->second) {
      pose_of[c.frame] = c.world_from_camera;
    }
    const Rig& rig = row.rig();
    Reconstruction rec;
    ModelCamera camera;
    camera.camera_id = 1;
    camera.model_id = static_cast<int>(rig.color.model);
    camera.width = static_cast<uint64_t>(rig.color.width);
    camera.height = static_cast<uint64_t>(rig.color.height);
    camera.params =
        CameraParamsColmapFromOpenCv(rig.color.model, rig.color.params);
    rec.cameras.push_back(camera);
    size_t without_pose = 0, used = 0;
    for (const Frame& f : row.frames(side)) {
      const auto p = pose_of.find(f.stem);
      if (p == pose_of.end()) {
        ++without_pose;
        continue;
      }
      ModelImage im;
      im.image_id = static_cast<image_t>(rec.images.size() + 1);
      im.camera_id = 1;
      im.name = fs::path(f.color_path).filename().string();
      im.cam_from_world = p->second.Inverse();
      rec.images.push_back(im);
      ++used;
    }
    if (used != pose_of.size()) {
      throw InputError(gt_path, std::to_string(pose_of.size() - used) +
                                    " ground-truth cameras of side \"" +
                                    SideName(side) + "\" are not frames of " +
                                    row.SideDir(side));
    }
    rec.Reindex();
    WriteModel(
        output_path, rec,
        output_type == "BIN" ? ModelFormat::kBinary : ModelFormat::kText);
    std::cout << "gt_model: " << SideName(side) << ": wrote " << used
              << " images (" << without_pose
              << " frames without a ground-truth pose) to " << output_path
              << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("gt_model",
                           "COLMAP model of a side's ground-truth camera poses "
                           "(to measure a stage without SfM errors)",
                           RunGtModel);

}  // namespace treemorph::cli
