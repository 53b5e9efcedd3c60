// treemorph build_trees --row_path ROW --workspace WS [--output WS/trees.json]
//     [--depth_subdir depth_refined] [--measurement_height_m 0.3]
//     [--slice_half_height_m 0.05] [--trunk_points tsdf|depth|observations]
//
// The per-tree input of `treemorph measure_trees` (trees.json,
// morphology/tree_inputs.h) after the semantic BA: morphology/build_trees.h
// (Eq. (8), morphology/two_sided_trunk.h). Reads
//   WS/merged/                    one COLMAP model of both sides (image
//                                 names "front/NNNNNN.png", "back/...")
//   WS/merged/front_semantics.json, back_semantics.json
//                                 each side's trunks and grounds in the
//                                 merged frame (semantic/semantic_objects.h)
//   ROW/SIDE/annotations/         the annotated frames' trunk polygons
//   ROW/SIDE/color, depth (or WS/SIDE/<depth_subdir> when it exists)
// and prints each tree's status.

#include <chrono>
#include <iomanip>
#include <iostream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/atomic_file.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/row_dataset.h"
#include "colmap_ext/row_model.h"
#include "morphology/build_trees.h"
#include "morphology/tree_inputs.h"
#include "semantic/semantic_objects.h"

namespace treemorph::cli {
namespace {

std::string Mm(const std::optional<double>& v) {
  if (!v) return "-";
  std::ostringstream s;
  s << std::fixed << std::setprecision(1) << *v * 1000.0;
  return s.str();
}

int RunBuildTrees(int argc, char** argv) {
  return RunGuarded("build_trees", [&] {
    std::string row_path, workspace, output, depth_subdir = "depth_refined";
    std::string front_annotations_path, back_annotations_path;
    RowLoadOptions load;
    BuildTreesOptions bo;
    TwoSidedTrunkOptions& t = bo.trunk;
    Options options("build_trees",
                    "Per-tree trunks (Eq. (8): one radius shared by both "
                    "sides' cylinders, plus each side alone) and local "
                    "grounds in the merged frame -> trees.json for "
                    "measure_trees.");
    options.AddRowOptions(&row_path, &load);
    options.AddRequired("workspace", &workspace,
                        "workspace holding merged/ (treemorph semantic_ba)");
    options.Add("output", &output, "trees.json (default WORKSPACE/trees.json)");
    options.Add("front_annotations_path", &front_annotations_path,
                "LabelMe folder of the front (default ROW/front/annotations)");
    options.Add("back_annotations_path", &back_annotations_path,
                "LabelMe folder of the back (default ROW/back/annotations)");
    options.Add("depth_subdir", &depth_subdir,
                "refined depth folder under WORKSPACE/SIDE/ (raw when absent)");
    options.Add("measurement_height_m", &bo.measurement_height_m,
                "height above the local ground along the axis, when the "
                "semantics give none");
    options.Add("slice_half_height_m", &t.slice_half_height_m,
                "trunk points within +- this of the measurement height");
    options.Add("trunk_points", &bo.trunk_points,
                "tsdf (fused nearby frames), depth (annotated frames), or "
                "observations (the semantics' annotated points)");
    options.Add("num_fused_frames", &bo.num_fused_frames,
                "tsdf: frames fused per annotated frame (itself included)");
    options.Add("tsdf_voxel_m", &bo.tsdf_voxel_m, "tsdf: voxel edge (m)");
    options.Add("crop_margin_m", &bo.crop_margin_m,
                "tsdf: depth kept within radius + this of the side's trunk");
    options.Add("max_depth_m", &bo.max_depth_m, "farther depth is ignored");
    options.Add("use_edges", &t.use_edges,
                "the boundary-line terms of the annotated frames");
    options.Add("point_sigma_m", &t.point_sigma_m, "trunk point noise (m)");
    options.Add("max_arc_deg", &t.max_arc_deg,
                "point term: each side's central arc within this angle of "
                "its view direction (90 = all)");
    options.Add("edge_residual", &t.edge_residual,
                "E_l form: ends (segment ends to the boundary plane) or "
                "normal (unit line difference, Eq. (8) literally)");
    options.Add("edge_gate_m", &t.edge_gate_m,
                "lines farther than this (m at the trunk) from the depth-only "
                "cylinder's boundaries are dropped");
    options.Add("edge_sigma_px", &t.edge_sigma_px, "boundary line noise (px)");
    options.Add("depth_effective_samples", &t.depth_effective_samples,
                "effective independent depth measurements per side");
    if (!options.Parse(argc, argv)) return 0;
    bo.Check();
    if (output.empty()) output = workspace + "/trees.json";
    const auto t0 = std::chrono::steady_clock::now();

    load.front_annotation_dir = front_annotations_path;
    load.back_annotation_dir = back_annotations_path;
    const RowDataset row = RowDataset::Load(row_path, load);
    const std::string model_path = workspace + "/merged";
    const Reconstruction merged = ReadModel(model_path);
    const SideSemantics front =
        ReadSideSemantics(model_path + "/front_semantics.json", "front");
    const SideSemantics back =
        ReadSideSemantics(model_path + "/back_semantics.json", "back");
    const MergedSide side_f = LoadMergedSide(row, Side::kFront, merged,
                                             model_path, workspace, depth_subdir);
    const MergedSide side_b = LoadMergedSide(row, Side::kBack, merged,
                                             model_path, workspace, depth_subdir);
    std::cout << "build_trees: " << side_f.frames.size() << " front and "
              << side_b.frames.size() << " back registered frames; trunk "
              << "points: " << bo.trunk_points << " ("
              << (side_f.use_refined ? "refined" : "raw") << " front depth, "
              << (side_b.use_refined ? "refined" : "raw") << " back depth)"
              << std::endl;

    const BuildTreesResult built = BuildTrees(side_f, side_b, front, back, bo);
    std::cout << "tree_id  status  d_both_mm  d_front_mm  d_back_mm  "
                 "axis_offset_mm  points_f/b  lines_f/b  ground"
              << std::endl;
    std::vector<TreeInput> trees;
    for (const BuiltTree& b : built.trees) {
      const TwoSidedTrunkResult& r = b.fit;
      std::cout << b.input.seed.id << "  " << b.status << "  "
                << Mm(b.input.trunk_diameter_m) << "  "
                << Mm(r.front.diameter_m) << "  " << Mm(r.back.diameter_m)
                << "  " << Mm(r.axis_offset_m) << "  "
                << r.front.num_slice_points << "/" << r.back.num_slice_points
                << "  " << r.front.num_edge_terms << "/"
                << r.back.num_edge_terms << " (-" << r.front.num_edge_rejected
                << "/-" << r.back.num_edge_rejected << ")  " << b.ground_source
                << std::endl;
      trees.push_back(b.input);
    }
    if (built.num_unregistered > 0) {
      std::cout << "build_trees: " << built.num_unregistered
                << " annotated frames are not in " << model_path << " (skipped)"
                << std::endl;
    }
    WriteStringAtomically(output, TreeInputsToJson(trees));
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
            .count();
    std::cout << "build_trees: " << trees.size() << " trees ("
              << built.num_both << " both sides, " << built.num_one
              << " one side only, " << built.num_none
              << " without diameter), " << std::fixed << std::setprecision(1)
              << seconds << " s; wrote " << output << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("build_trees",
                           "trees.json for measure_trees: Eq. (8) two-sided "
                           "trunk diameter per tree, local grounds",
                           RunBuildTrees);

}  // namespace treemorph::cli
