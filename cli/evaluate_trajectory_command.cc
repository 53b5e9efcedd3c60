// treemorph evaluate_trajectory: absolute trajectory error of a COLMAP model
// of one side (or of a merged model) against ground_truth.json.

#include <filesystem>
#include <iomanip>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/ground_truth.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/trajectory_metrics.h"

namespace treemorph::cli {
namespace {

namespace fs = std::filesystem;

int RunEvaluateTrajectory(int argc, char** argv) {
  std::string gt_path, model_path, side = "auto", alignment = "se3", output;
  Options options(
      "evaluate_trajectory",
      "Absolute trajectory error (camera centres) of a COLMAP model against "
      "ground_truth.json after an SE(3) (default: tests metric scale) or "
      "Sim(3) alignment. Images are matched to ground-truth frames by file "
      "stem; a name 'front/000012.png' selects the side, otherwise --side.");
  options.AddRequired("ground_truth", &gt_path, "ground_truth.json of the row");
  options.AddRequired("input_path", &model_path, "COLMAP model (bin or txt)");
  options.Add("side", &side, "front, back, or auto (from the image names)");
  options.Add("alignment", &alignment, "se3 or sim3");
  options.Add("output", &output, "optional JSON with the figures");
  return RunGuarded("evaluate_trajectory", [&]() -> int {
    if (!options.Parse(argc, argv)) return 0;
    if (alignment != "se3" && alignment != "sim3") {
      throw std::invalid_argument("--alignment must be se3 or sim3");
    }
    if (side != "auto" && side != "front" && side != "back") {
      throw std::invalid_argument("--side must be front, back or auto");
    }
    const GroundTruth gt = ReadGroundTruth(gt_path);
    const Reconstruction rec = ReadModel(model_path);
    std::map<std::string, Eigen::Vector3d> truth;  // "side/stem" -> centre
    for (const auto& [s, cams] : gt.cameras) {
      for (const auto& c : cams) {
        truth[s + "/" + c.frame] = c.world_from_camera.translation;
      }
    }
    std::vector<Eigen::Vector3d> est, ref;
    size_t unmatched = 0;
    for (const auto& image : rec.images) {
      const fs::path name(image.name);
      std::string s = side;
      if (name.has_parent_path()) s = name.parent_path().filename().string();
      if (s == "auto") {
        throw std::invalid_argument(
            "image names carry no side ('" + image.name + "'): pass --side");
      }
      const auto it = truth.find(s + "/" + name.stem().string());
      if (it == truth.end()) {
        ++unmatched;
        continue;
      }
      est.push_back(image.cam_from_world.Inverse().translation);
      ref.push_back(it->second);
    }
    if (est.size() < 3) {
      throw InputError(model_path, "only " + std::to_string(est.size()) +
                                       " images match ground-truth frames");
    }
    const TrajectoryError e =
        ComputeTrajectoryError(est, ref, alignment == "sim3");
    std::cout << std::fixed << std::setprecision(5)
              << "poses: " << e.num_poses << " (unmatched " << unmatched
              << ")\nalignment: " << alignment
              << "\nATE RMS (m): " << e.ate_rms_m
              << "\nATE mean (m): " << e.ate_mean_m
              << "\nATE max (m): " << e.ate_max_m
              << "\nscale error (%): " << e.scale_error_percent << std::endl;
    if (!output.empty()) {
      nlohmann::json j = {{"poses", e.num_poses},
                          {"unmatched", unmatched},
                          {"alignment", alignment},
                          {"ate_rms_m", e.ate_rms_m},
                          {"ate_mean_m", e.ate_mean_m},
                          {"ate_max_m", e.ate_max_m},
                          {"scale_error_percent", e.scale_error_percent}};
      WriteStringAtomically(output, j.dump(2) + "\n");
    }
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("evaluate_trajectory",
                           "ATE and scale error of a model against ground truth",
                           RunEvaluateTrajectory);

}  // namespace treemorph::cli
