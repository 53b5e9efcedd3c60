// treemorph fuse_cloud --row_path ROW --workspace WS
//     [--output WS/merged_cloud.ply] [--depth_subdir depth_refined]
//     [--voxel_m 0.01] [--frame_stride 1] [--max_depth_m 4]
//
// The merged dense cloud of a row, the input of `treemorph measure_trees
// --points_path` (morphology/fused_cloud.h): every registered frame of
// WS/merged (image names "front/NNNNNN.png", "back/...") back-projected with
// its merged pose, using the refined depth WS/SIDE/<depth_subdir>/NNNNNN.png
// when that folder exists (per frame; a frame missing there falls back to
// the raw ROW/SIDE/depth and is counted), else the raw depth; voxel-averaged
// and free-space filtered. On the default synthetic row the free-space
// filter removes the mixed pixels that each side's camera records through
// the gaps of a crown, which inflated every canopy hull (mean hull error
// +29 % -> +18 %, alpha shape |13.6| -> |9.7| %, bench/RESULTS.md). Written
// as a binary PLY (x y z float, red green blue uchar, side char;
// morphology/ply_io.h).

#include <chrono>
#include <iostream>
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/row_dataset.h"
#include "colmap_ext/row_model.h"
#include "morphology/fused_cloud.h"
#include "morphology/ply_io.h"

namespace treemorph::cli {
namespace {

int RunFuseCloud(int argc, char** argv) {
  return RunGuarded("fuse_cloud", [&] {
    std::string row_path, workspace, output, depth_subdir = "depth_refined";
    RowLoadOptions load;
    FuseCloudOptions fo;
    Options options("fuse_cloud",
                    "Back-projects every registered frame's depth (refined "
                    "when WORKSPACE/SIDE/<depth_subdir> exists) with its "
                    "merged pose; coloured, voxel-averaged; removes the "
                    "points that the cameras see through (free-space "
                    "violations); writes a PLY for measure_trees "
                    "--points_path.");
    options.AddRowOptions(&row_path, &load);
    options.AddRequired("workspace", &workspace,
                        "workspace holding merged/ (treemorph semantic_ba)");
    options.Add("output", &output, "PLY (default WORKSPACE/merged_cloud.ply)");
    options.Add("depth_subdir", &depth_subdir,
                "refined depth folder under WORKSPACE/SIDE/ (raw depth when "
                "absent)");
    options.Add("voxel_m", &fo.voxel_m, "voxel edge of the averaging (metres)");
    options.Add("frame_stride", &fo.frame_stride,
                "use every n-th registered frame of each side");
    options.Add("min_depth_m", &fo.min_depth_m,
                "nearer depth pixels are skipped");
    options.Add("max_depth_m", &fo.max_depth_m,
                "farther depth pixels are skipped");
    options.Add("free_space_filter", &fo.free_space_filter,
                "remove points that the frames of either side see through "
                "(semantic/free_space_filter.h)");
    options.Add("free_space_stride", &fo.free_space_stride,
                "test against every n-th fused frame");
    options.Add("free_space_margin_m", &fo.free_space.margin_m,
                "seen-through margin at depth 0 (metres)");
    options.Add("free_space_margin_per_m", &fo.free_space.margin_per_m,
                "margin growth per metre of depth");
    options.Add("free_space_min_violations", &fo.free_space.min_violations,
                "views that must see through a point to remove it");
    if (!options.Parse(argc, argv)) return 0;
    fo.Check();
    if (output.empty()) output = workspace + "/merged_cloud.ply";
    const auto t0 = std::chrono::steady_clock::now();

    const RowDataset row = RowDataset::Load(row_path, load);
    const std::string model_path = workspace + "/merged";
    const Reconstruction model = ReadModel(model_path);
    std::vector<MergedSide> sides;
    for (Side side : {Side::kFront, Side::kBack}) {
      sides.push_back(LoadMergedSide(row, side, model, model_path, workspace,
                                     depth_subdir));
    }
    const FusedCloud fused = FuseMergedCloud(sides, fo, model_path);
    for (size_t i = 0; i < sides.size(); ++i) {
      const MergedSide& s = sides[i];
      const FusedSideStats& st = fused.sides[i];
      std::cout << "fuse_cloud: " << SideName(s.side) << ": " << st.num_used
                << " of " << s.frames.size() << " registered frames ("
                << (s.use_refined ? "refined depth " + s.refined_dir.string()
                                  : std::string("raw depth"))
                << (st.num_raw_fallback
                        ? ", " + std::to_string(st.num_raw_fallback) +
                              " frames fell back to raw depth"
                        : std::string())
                << (st.num_no_depth ? ", " + std::to_string(st.num_no_depth) +
                                          " without depth skipped"
                                    : std::string())
                << "), " << st.voxels_after << " voxels so far" << std::endl;
    }
    if (fo.free_space_filter) {
      std::cout << "fuse_cloud: free-space filter: "
                << fused.num_free_space_views << " views, "
                << (fused.num_fused - fused.cloud.size()) << " of "
                << fused.num_fused << " points seen through and removed"
                << std::endl;
    }
    WritePointCloudPly(output, fused.cloud);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
            .count();
    std::cout << "fuse_cloud: " << fused.num_points_in << " depth points in, "
              << fused.cloud.size() << " points out (voxel " << fo.voxel_m
              << " m, " << (fused.table_bytes >> 20) << " MB voxel table"
              << (fused.num_out_of_range
                      ? ", " + std::to_string(fused.num_out_of_range) +
                            " points beyond +-32767 voxels of the first "
                            "dropped"
                      : std::string())
              << "), " << seconds << " s; wrote " << output << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("fuse_cloud",
                           "merged dense cloud: every registered frame's depth "
                           "with its merged pose, voxel-averaged, free-space "
                           "filtered -> PLY",
                           RunFuseCloud);

}  // namespace treemorph::cli
