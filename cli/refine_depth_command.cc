// treemorph refine_depth --row_path ROW --side SIDE --input_path METRIC_MODEL
//                        --output_path DIR [options]
//
// Depth refinement of Sec. "Trunk Fitting and Local Ground Estimation"
// (semantic/depth_refinement.h): per registered frame, TSDF fusion of the
// closest frames by pose, removal of raw pixels far from the ray-cast fused
// depth, then the floating-pixel filter. Frames the model did not register
// get the floating-pixel filter only. Writes 16-bit depth PNGs with the
// frames' stems into DIR (suggested: WORKSPACE/SIDE/depth_refined); refuses
// to write into the row's raw depth or colour folder. Prints the pixels each
// filter removed, per frame and in total.

#include <algorithm>
#include <cstdio>
#include <iostream>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/error.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/row_dataset.h"
#include "colmap_ext/row_model.h"
#include "semantic/depth_refinement.h"
#include "semantic/side_depth_refinement.h"

namespace treemorph::cli {
namespace {

int RunRefineDepth(int argc, char** argv) {
  return RunGuarded("refine_depth", [&] {
    std::string row_path, side_name, input_path, output_path;
    DepthRefinementOptions o;
    double sigma_disparity_px = 0.1;
    double relative_sigma = 0.01;
    RowLoadOptions load;
    SideDepthPlanOptions plan_options;
    Options options(
        "refine_depth",
        "Refines the depth frames of one side: TSDF fusion of the closest "
        "frames (metric poses), removal of raw pixels far from the fused "
        "depth, and of floating pixels. Writes 16-bit PNGs with the same "
        "stems into --output_path (never into the raw depth folder).");
    options.AddRowOptions(&row_path, &load);
    options.AddRequired("side", &side_name, "front or back");
    std::string annotations_path;
    options.Add("annotations_path", &annotations_path,
                "LabelMe folder whose frames --frames annotated refines "
                "(default ROW/SIDE/annotations; the automatic path's is "
                "WS/SIDE/annotations_auto)");
    options.AddRequired("input_path", &input_path,
                        "metric COLMAP model of the side (e.g. "
                        "WORKSPACE/SIDE/metric)");
    options.AddRequired("output_path", &output_path,
                        "folder for the refined depth frames (suggested: "
                        "WORKSPACE/SIDE/depth_refined)");
    options.Add("num_fused_frames", &o.num_fused_frames,
                "frames fused per refined frame (the frame included)");
    options.Add("angle_weight_m_per_rad", &o.angle_weight_m_per_rad,
                "pose distance: centre distance + this x optical-axis angle");
    options.Add("voxel_size_m", &o.tsdf.voxel_size_m, "TSDF voxel size");
    options.Add("truncation_voxels", &o.tsdf.truncation_voxels,
                "TSDF truncation in voxels");
    options.Add("min_depth_m", &o.tsdf.min_depth_m, "fusion depth range min");
    options.Add("max_depth_m", &o.tsdf.max_depth_m,
                "fusion depth range max (pixels beyond are not checked)");
    options.Add("carving_weight", &o.tsdf.carving_weight,
                "weight of free-space observations (0 = no carving)");
    options.Add("sigma_disparity_px", &sigma_disparity_px,
                "stereo disparity noise (used with rig stereo_baseline_m)");
    options.Add("relative_sigma", &relative_sigma,
                "depth noise / depth when the rig has no stereo baseline");
    options.Add("consistency_sigmas", &o.consistency_sigmas,
                "drop a pixel when |raw - fused| > this x sigma_z(z) ...");
    options.Add("min_consistency_threshold_m", &o.min_consistency_threshold_m,
                "... or this, whichever is larger");
    options.Add("floating_radius_m", &o.floating_radius_m,
                "floating filter: neighbour radius");
    options.Add("floating_min_neighbors", &o.floating_min_neighbors,
                "floating filter: minimum neighbours (0 = off)");
    options.Add("floating_noise_sigmas", &o.floating_noise_sigmas,
                "floating filter: radius at least this x sigma_z(z)");
    options.Add("floating_pixel_footprints", &o.floating_pixel_footprints,
                "floating filter: radius at least this many pixel footprints");
    options.Add("frames", &plan_options.frames,
                "all: TSDF-refine every registered frame; annotated: only the "
                "annotated frames and their --annotated_neighbors neighbours "
                "(what trunk fitting uses), the others get the floating "
                "filter only");
    options.Add("annotated_neighbors", &plan_options.annotated_neighbors,
                "with --frames annotated: neighbours on each side also "
                "refined (0: the trunk fit uses the annotated frame's depth "
                "and only the neighbours' polygons)");
    options.Add("num_threads", &o.tsdf.num_threads, "worker threads");
    if (!options.Parse(argc, argv)) return 0;
    o.Check();
    plan_options.Check();
    const Side side = ParseSide(side_name);
    (side == Side::kFront ? load.front_annotation_dir
                          : load.back_annotation_dir) = annotations_path;
    const RowDataset row = RowDataset::Load(row_path, load);
    const std::string side_dir = row.SideDir(side);
    const Reconstruction model = ReadModel(input_path);
    const SideDepthPlan plan = PlanSideDepthRefinement(
        row.frames(side), FramePosesFromModel(row.frames(side), model, input_path),
        plan_options, input_path, side_dir);
    const DepthNoiseModel noise =
        DepthNoiseModel::FromRig(row.rig(), sigma_disparity_px, relative_sigma);
    std::cout << "Refining " << plan.refined.size() << " of "
              << plan.registered.size() << " registered frames of "
              << side_dir << " (" << plan.floating_only.size() << " frames, "
              << plan.num_floating_only_registered
              << " of them registered, floating filter only); noise model: "
              << (noise.stereo_baseline_m ? "stereo" : "relative") << "\n";
    const SideDepthRefinementReport report = RefineSideDepth(
        row, side, plan, noise, o, output_path,
        [](size_t n, size_t total, const Frame& frame,
           const DepthRefinementReport& r) {
          char line[256];
          std::snprintf(line, sizeof(line),
                        "[%zu/%zu] %s: fused %d, removed inconsistent %zu, no "
                        "surface %zu, floating %zu of %zu (%.2f s)",
                        n + 1, total, frame.stem.c_str(), r.num_fused_frames,
                        r.num_removed_inconsistent, r.num_removed_no_surface,
                        r.num_removed_floating, r.num_valid_input,
                        r.fusion_seconds + r.filter_seconds);
          std::cout << line << std::endl;
        });
    const DepthRefinementReport& total = report.total;
    std::cout << "Frames written: " << report.num_written << " into "
              << output_path << "\n"
              << "Valid input pixels: " << total.num_valid_input << "\n"
              << "Removed (fused depth inconsistent): "
              << total.num_removed_inconsistent << "\n"
              << "Removed (no fused surface): " << total.num_removed_no_surface
              << "\n"
              << "Removed (floating): " << total.num_removed_floating << "\n"
              << "Removed (floating, frames not TSDF-refined): "
              << report.num_removed_floating_only << "\n"
              << "Not checked (outside fusion depth range): "
              << total.num_unchecked_range << "\n"
              << "Time: " << report.seconds << " s ("
              << report.seconds / std::max<size_t>(1, plan.refined.size())
              << " s per refined frame)" << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("refine_depth",
                           "TSDF + floating-pixel refinement of a side's "
                           "depth frames (writes a new folder)",
                           RunRefineDepth);

}  // namespace treemorph::cli
