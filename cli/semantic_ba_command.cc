// treemorph semantic_ba --row_path ROW --workspace WS [options]
//
// Semantic bundle adjustment of the two sides (Eq. (9),
// merge/semantic_ba.h). Reads
//   WS/front/metric, WS/back/metric          (metric COLMAP models)
//   WS/front/semantics.json, WS/back/semantics.json
//   WS/initial_transform.json                (treemorph align_sides)
//   ROW/rig.json and ROW/SIDE/depth/         (depth terms of Eq. (2))
// and writes, atomically,
//   WS/merged/                both sides in the front frame, one COLMAP
//                             model, image names "front/..." / "back/...";
//                             plus front_semantics.json / back_semantics.json
//                             (each side's objects in the merged frame)
//   WS/alignment.json         per tree the front/back trunk axis distance at
//                             the measurement height after the initial
//                             transformation and after semantic BA, the
//                             cost of every iteration, and for each solve
//                             ("solves": eq9, prealignment,
//                             tilt_reset_object_fit) its iterations, cap and
//                             whether it was reached, Ceres' termination type
//                             and message, initial and final cost.
// Prints one line per iteration (cost per term), the report, one line
// "semantic_ba: Eq. (9) solve: N iterations (cap C, reached / not reached),
// TYPE: message cost A -> B, T s; pre-alignment: ..." and the time of each
// part.

#include <chrono>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <map>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/atomic_file.h"
#include "colmap_ext/depth_ba.h"
#include "colmap_ext/error.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/row_dataset.h"
#include "colmap_ext/row_model.h"
#include "merge/alignment_metrics.h"
#include "merge/initial_transform.h"
#include "merge/merge_reconstructions.h"
#include "merge/semantic_ba.h"
#include "semantic/semantic_objects.h"

namespace treemorph::cli {
namespace {

namespace fs = std::filesystem;

std::vector<DepthObservation> SideDepth(const RowDataset& row, Side side,
                                        const Reconstruction& rec,
                                        const std::string& model_path) {
  size_t unknown = 0;
  const DepthProvider depth = RowDepthProvider(row, side, &unknown);
  DepthObservationStats stats;
  std::vector<DepthObservation> obs = CollectDepthObservations(
      rec, row.rig(), depth, DepthObservationOptions(), &stats);
  if (unknown > 0) {
    throw InputError(model_path, std::to_string(unknown) +
                                     " model images are not frames of " +
                                     row.SideDir(side));
  }
  std::cout << "semantic_ba: " << SideName(side) << ": " << rec.images.size()
            << " images, " << rec.points3D.size() << " points, "
            << stats.num_used << " depth observations" << std::endl;
  return obs;
}

int RunSemanticBa(int argc, char** argv) {
  return RunGuarded("semantic_ba", [&] {
    std::string row_path, workspace, initial_path, output_type = "BIN";
    RowLoadOptions load;
    SemanticBundleAdjustmentOptions o;
    Options options("semantic_ba",
                    "Semantic bundle adjustment of both sides (Eq. (9)): "
                    "writes WORKSPACE/merged/ and WORKSPACE/alignment.json.");
    options.AddRowOptions(&row_path, &load);
    options.AddRequired("workspace", &workspace, "workspace of the row");
    options.Add("initial_transform", &initial_path,
                "initial transformation JSON (default "
                "WORKSPACE/initial_transform.json)");
    options.Add("lambda_s", &o.lambda_s, "semantic weight lambda_s (1/m^2)");
    options.Add("huber_reprojection_px", &o.huber_reprojection_px,
                "Huber threshold of E_o (px)");
    options.Add("huber_depth_px", &o.huber_depth_px,
                "Huber threshold of E_i (px)");
    options.Add("huber_semantic_m", &o.huber_semantic_m,
                "Huber threshold of phi (m)");
    options.Add("depth_weight", &o.depth_weight, "weight of E_i");
    options.Add("depth_gate_sigmas", &o.depth_gate_sigmas,
                "E_i association gate as in depth_ba: a depth further than "
                "max(this x sigma_z, depth_gate_min_m) from its point's model "
                "depth is another surface and left out (0 = off)");
    options.Add("depth_gate_min_m", &o.depth_gate_min_m,
                "floor of the E_i association gate (m)");
    options.Add("ground_height_weight", &o.ground_height_weight,
                "weight of the ground-height terms that keep the two sides' "
                "grounds at one height inside the phi_0 slab (0, the "
                "default = Eq. (9) as printed; see merge/semantic_ba.h)");
    options.Add("frame_point_correlation", &o.frame_point_correlation,
                "intra-frame correlation of the annotated points' errors: "
                "each frame's points weigh as m / (1 + (m - 1) rho) "
                "independent ones (0, the default: Eq. (9) as printed; "
                "negative: the estimate from the trunk residuals, which "
                "alignment.json reports either way)");
    options.Add("use_depth", &o.use_depth, "include the E_i terms");
    options.Add("use_semantics", &o.use_semantics,
                "include the semantic terms (0: Eq. (2) only)");
    options.Add("max_points_per_observation", &o.max_points_per_observation,
                "annotated depth points used per frame and object");
    options.Add("max_num_iterations", &o.max_num_iterations,
                "safety cap on the LM iterations of the Eq. (9) solve, which "
                "stops on its tolerances (0: the initial transformation "
                "only)");
    options.Add("prealignment_max_num_iterations",
                &o.prealignment_max_num_iterations,
                "safety cap on the LM iterations of the pre-alignment");
    options.Add("function_tolerance", &o.function_tolerance,
                "Eq. (9) solve: stop when an iteration changes the cost by "
                "less than this fraction");
    options.Add("parameter_tolerance", &o.parameter_tolerance,
                "Eq. (9) solve: stop when a step is shorter than this "
                "fraction of the parameter vector");
    options.Add("pose_motion_tolerance_m", &o.pose_motion_tolerance_m,
                "Eq. (9) solve: also stop when no camera or object moves by "
                "more than this (m; its centre + 1 m x its rotation angle) in "
                "3 successful iterations in a row (0: off)");
    options.Add("linear_solver", &o.linear_solver,
                "Ceres linear solver: sparse_schur, iterative_schur or "
                "dense_schur");
    options.Add("use_trunks", &o.use_trunks,
                "include the trunk (cylinder, phi_1) objects");
    options.Add("use_grounds", &o.use_grounds,
                "include the ground (plane, phi_0) objects");
    options.Add("keep_initial_tilt", &o.keep_initial_tilt,
                "undo the sides' relative tilt change (0: Eq. (9) as solved)");
    options.Add("prealignment", &o.prealignment,
                "run the pre-alignment stage (trunk axis terms) before Eq. (9)");
    options.Add("num_threads", &o.num_threads, "Ceres threads");
    options.Add("output_type", &output_type, "BIN or TXT");
    if (!options.Parse(argc, argv)) return 0;
    o.Check();
    if (output_type != "BIN" && output_type != "TXT") {
      throw std::invalid_argument("--output_type must be BIN or TXT");
    }
    if (initial_path.empty())
      initial_path = workspace + "/initial_transform.json";

    using Clock = std::chrono::steady_clock;
    const auto seconds_since = [](Clock::time_point t) {
      return std::chrono::duration<double>(Clock::now() - t).count();
    };
    const auto t_read = Clock::now();
    const RowDataset row = RowDataset::Load(row_path, load);
    SemanticBundleAdjustmentInput in;
    const std::string front_model = workspace + "/front/metric";
    const std::string back_model = workspace + "/back/metric";
    in.front = ReadModel(front_model);
    in.back = ReadModel(back_model);
    in.front_semantics = ReadSideSemantics(workspace + "/front/semantics.json", "front");
    in.back_semantics = ReadSideSemantics(workspace + "/back/semantics.json", "back");
    const InitialTransformFile initial = ReadInitialTransform(initial_path);
    in.front_from_back = initial.front_from_back;
    in.excluded = initial.rejected;
    const double read_s = seconds_since(t_read);
    const auto t_depth = Clock::now();
    if (o.use_depth) {
      in.front_depth = SideDepth(row, Side::kFront, in.front, front_model);
      in.back_depth = SideDepth(row, Side::kBack, in.back, back_model);
    }

    const double depth_s = seconds_since(t_depth);
    const SemanticBundleAdjustmentResult r =
        SemanticBundleAdjust(row.rig(), in, o);
    std::cout << "semantic_ba: " << r.report.ToString() << std::endl;
    std::cout << "semantic_ba: " << r.report.SolveLine() << std::endl;
    const AlignmentSummary before = Summarize(r.alignment_initial);
    const AlignmentSummary after = Summarize(r.alignment_final);
    std::cout << std::fixed << std::setprecision(2)
              << "semantic_ba: trunk misalignment at the measurement height: "
                 "mean "
              << before.mean_m * 1000 << " -> " << after.mean_m * 1000
              << " mm, max " << before.max_m * 1000 << " -> "
              << after.max_m * 1000 << " mm over " << after.num_trees
              << " trees" << std::endl;

    const auto t_write = Clock::now();
    const Reconstruction merged = MergeReconstructions(r.front, r.back);
    const std::string merged_path = workspace + "/merged";
    WriteFolderAtomically(merged_path, [&](const std::string& tmp) {
      WriteModel(
          tmp, merged,
          output_type == "BIN" ? ModelFormat::kBinary : ModelFormat::kText);
      WriteSideSemantics(tmp + "/front_semantics.json", r.front_semantics);
      WriteSideSemantics(tmp + "/back_semantics.json", r.back_semantics);
    });
    WriteStringAtomically(workspace + "/alignment.json", AlignmentToJson(r));
    std::cout << "semantic_ba: wrote " << merged_path << " and " << workspace
              << "/alignment.json" << std::endl;
    std::cout << std::setprecision(1) << "semantic_ba: time: reading "
              << read_s << " s, depth observations " << depth_s
              << " s, adjustment " << r.report.time_s << " s (pre-alignment "
              << r.report.prealignment_solve.time_s << " s, Eq. (9) "
              << r.report.solve.time_s << " s), writing "
              << seconds_since(t_write) << " s" << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("semantic_ba",
                           "semantic bundle adjustment of both sides (Eq. (9)) "
                           "-> WORKSPACE/merged, alignment.json",
                           RunSemanticBa);

}  // namespace treemorph::cli
