// treemorph evaluate_measurements: a row's measurements.csv against its
// ground_truth.json (morphology/evaluation.h): per tree measured, true and
// error of the trunk diameter (both sides, each side alone), tree height and
// canopy volumes; then mean / max absolute errors.

#include <iostream>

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
  return RunGuarded("evaluate_measurements", [&]() -> int {
    if (!options.Parse(argc, argv)) return 0;
    const GroundTruth gt = ReadGroundTruth(gt_path);
    const std::vector<MeasuredTree> measured =
        ReadMeasuredTrees(measurements_path);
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
