// treemorph evaluate_measurements: a row's measurements.csv against its
// ground_truth.json (morphology/evaluation.h): per tree measured, true and
// error of the trunk diameter (both sides, each side alone), tree height and
// canopy volumes; then mean / max absolute errors.

#include <filesystem>
#include <iostream>
#include <limits>
#include <map>

#include "colmap_ext/error.h"
#include "colmap_ext/json_util.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/trajectory_metrics.h"

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/atomic_file.h"
#include "colmap_ext/ground_truth.h"
#include "morphology/evaluation.h"

namespace treemorph::cli {
namespace {

int RunEvaluateMeasurements(int argc, char** argv) {
  std::string measurements_path, gt_path, output;
  Options options(
      "evaluate_measurements",
      "Compares measurements.csv with ground_truth.json: per-tree table and "
      "mean / max absolute errors (diameter mm, height cm, volumes %).");
  options.AddRequired("measurements", &measurements_path,
                      "measurements.csv (treemorph measure_trees)");
  options.AddRequired("ground_truth", &gt_path, "ground_truth.json of the row");
  options.Add("output", &output, "optional JSON with every figure");
  std::string match_model;
  double match_distance_m = 0.25;
  options.Add("match_by_position", &match_model,
              "merged model (WS/merged): match the measured trees to the "
              "true ones by where their trunks stand instead of by id (rows "
              "measured without annotation number their trees along the "
              "row); the model's cameras are aligned to the truth's (SE(3)) "
              "and each trunk base (WS/measurements.json beside the CSV) "
              "takes the id of the true trunk nearest to it");
  options.Add("match_distance_m", &match_distance_m,
              "--match_by_position: farthest true trunk a measured one may "
              "take the id of (half the smallest tree spacing)");
  return RunGuarded("evaluate_measurements", [&]() -> int {
    if (!options.Parse(argc, argv)) return 0;
    const GroundTruth gt = ReadGroundTruth(gt_path);
    std::vector<MeasuredTree> measured = ReadMeasuredTrees(measurements_path);
    if (!match_model.empty()) {
      namespace fs = std::filesystem;
      const Reconstruction model = ReadModel(match_model);
      std::vector<Eigen::Vector3d> a, b;
      for (const ModelImage& im : model.images) {
        const image_t id = im.image_id;
        const fs::path name = im.name;
        const std::string side = name.parent_path().string();
        const auto cams = gt.cameras.find(side);
        if (cams == gt.cameras.end()) continue;
        for (const GroundTruthCamera& c : cams->second) {
          if (c.frame == name.stem().string()) {
            a.push_back(model.ProjectionCenter(id));
            b.push_back(c.world_from_camera.translation);
          }
        }
      }
      RequireInput(a.size() >= 3, match_model,
                   "fewer than 3 model images are ground-truth cameras "
                   "(names SIDE/STEM.png)");
      const Sim3d truth_from_model = AlignPoints(a, b, /*with_scale=*/false);
      const std::string json_path =
          (fs::path(measurements_path).parent_path() / "measurements.json")
              .string();
      const auto j = json_util::Parse(ReadFileToString(json_path), json_path);
      std::map<std::string, Eigen::Vector3d> base;
      for (const auto& t : json_util::Member(j, "trees", json_path, "")) {
        if (!t.contains("details") || !t["details"].contains("trunk") ||
            !t["details"]["trunk"].contains("base")) {
          continue;
        }
        base[t["tree_id"].get<std::string>()] = json_util::Vector3(
            t["details"]["trunk"]["base"], json_path, "details.trunk.base");
      }
      std::map<std::string, std::string> rename;
      for (const auto& [id, x] : base) {
        const Eigen::Vector3d w = truth_from_model * x;
        double best = match_distance_m;
        std::string best_id;
        for (const GroundTruthTree& t : gt.trees) {
          if (!t.trunk || !t.trunk->has_geometry) continue;
          const double d = (t.trunk->base - w).head<2>().norm();
          if (d < best) {
            best = d;
            best_id = t.id;
          }
        }
        if (!best_id.empty()) rename[id] = best_id;
        std::cout << "match_by_position: " << id << " -> "
                  << (best_id.empty() ? "(no true trunk within range)"
                                      : best_id)
                  << "\n";
      }
      for (MeasuredTree& m : measured) {
        const auto it = rename.find(m.tree_id);
        m.tree_id = it != rename.end() ? it->second : "unmatched:" + m.tree_id;
      }
    }
    const RowEvaluation e = EvaluateMeasurements(measured, gt);
    std::cout << RowEvaluationTable(e);
    if (!output.empty()) WriteStringAtomically(output, RowEvaluationToJson(e));
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("evaluate_measurements",
                           "per-tree errors of measurements.csv against "
                           "ground_truth.json",
                           RunEvaluateMeasurements);

}  // namespace treemorph::cli
