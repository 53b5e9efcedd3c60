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
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/error.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/row_dataset.h"
#include "semantic/depth_refinement.h"
#include "colmap_ext/row_model.h"

namespace treemorph::cli {
namespace {
namespace fs = std::filesystem;

bool SameFolder(const fs::path& a, const fs::path& b) {
  std::error_code ec;
  if (fs::exists(a, ec) && fs::exists(b, ec)) return fs::equivalent(a, b, ec);
  return fs::weakly_canonical(a, ec) == fs::weakly_canonical(b, ec);
}

int RunRefineDepth(int argc, char** argv) {
  return RunGuarded("refine_depth", [&] {
    std::string row_path, side_name, input_path, output_path;
    DepthRefinementOptions o;
    double sigma_disparity_px = 0.1;
    double relative_sigma = 0.01;
    RowLoadOptions load;
    std::string frames_mode = "all";
    int annotated_neighbors = 0;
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
    options.Add("frames", &frames_mode,
                "all: TSDF-refine every registered frame; annotated: only the "
                "annotated frames and their --annotated_neighbors neighbours "
                "(what trunk fitting uses), the others get the floating "
                "filter only");
    options.Add("annotated_neighbors", &annotated_neighbors,
                "with --frames annotated: neighbours on each side also "
                "refined (0: the trunk fit uses the annotated frame's depth "
                "and only the neighbours' polygons)");
    options.Add("num_threads", &o.tsdf.num_threads, "worker threads");
    if (!options.Parse(argc, argv)) return 0;
    o.Check();
    if (frames_mode != "all" && frames_mode != "annotated") {
      throw std::invalid_argument("--frames must be all or annotated");
    }
    if (annotated_neighbors < 0) {
      throw std::invalid_argument("--annotated_neighbors must be >= 0");
    }
    const Side side = ParseSide(side_name);

    (side == Side::kFront ? load.front_annotation_dir
                          : load.back_annotation_dir) = annotations_path;
    const RowDataset row = RowDataset::Load(row_path, load);
    const fs::path side_dir = row.SideDir(side);
    const fs::path out_dir = output_path;
    for (const char* protected_dir : {"depth", "color"}) {
      if (SameFolder(out_dir, side_dir / protected_dir)) {
        throw InputError(output_path,
                         std::string("refusing to write refined depth into "
                                     "the row's ") +
                             protected_dir +
                             " folder; choose another --output_path (e.g. "
                             "WORKSPACE/" +
                             SideName(side) + "/depth_refined)");
      }
    }
    const Reconstruction model = ReadModel(input_path);
    const std::vector<Frame>& all_frames = row.frames(side);
    const std::vector<std::optional<Rigid3d>> all_poses =
        FramePosesFromModel(all_frames, model, input_path);

    // Frames TSDF-refined: every registered one, or (--frames annotated)
    // those within annotated_neighbors of an annotated frame.
    std::vector<char> wanted(all_frames.size(), frames_mode == "all");
    if (frames_mode == "annotated") {
      for (size_t i = 0; i < all_frames.size(); ++i) {
        if (all_frames[i].annotation_path.empty()) continue;
        const size_t lo = i >= static_cast<size_t>(annotated_neighbors)
                              ? i - annotated_neighbors
                              : 0;
        const size_t hi = std::min(all_frames.size() - 1,
                                   i + static_cast<size_t>(annotated_neighbors));
        for (size_t j = lo; j <= hi; ++j) wanted[j] = 1;
      }
    }
    std::vector<size_t> registered;  // indices into all_frames
    std::vector<Rigid3d> poses;
    std::vector<size_t> refined_index;  // into registered, TSDF-refined ones
    std::vector<size_t> unregistered;   // floating filter only
    for (size_t i = 0; i < all_frames.size(); ++i) {
      if (all_frames[i].depth_path.empty()) continue;
      if (all_poses[i]) {
        if (wanted[i]) refined_index.push_back(registered.size());
        registered.push_back(i);
        poses.push_back(*all_poses[i]);
      } else {
        unregistered.push_back(i);
      }
    }
    if (registered.empty()) {
      throw InputError(input_path, "no frame of " + side_dir.string() +
                                       " with depth is registered in the "
                                       "model");
    }
    std::error_code ec;
    fs::create_directories(out_dir, ec);
    if (!fs::is_directory(out_dir)) {
      throw InputError(output_path, "cannot create the output folder");
    }
    const Rig& rig = row.rig();
    const DepthNoiseModel noise =
        DepthNoiseModel::FromRig(rig, sigma_disparity_px, relative_sigma);
    // Registered frames not refined: floating filter only.
    size_t num_floating_only_registered = 0;
    for (size_t k = 0; k < registered.size(); ++k) {
      if (std::find(refined_index.begin(), refined_index.end(), k) ==
          refined_index.end()) {
        unregistered.push_back(registered[k]);
        ++num_floating_only_registered;
      }
    }
    std::cout << "Refining " << refined_index.size() << " of "
              << registered.size() << " registered frames of "
              << side_dir.string() << " (" << unregistered.size()
              << " frames, " << num_floating_only_registered
              << " of them registered, floating filter only); noise model: "
              << (noise.stereo_baseline_m ? "stereo" : "relative") << "\n";
    DepthSequenceRefiner refiner(rig.color, noise, o, poses, [&](size_t k) {
      return row.ReadDepthMetres(all_frames[registered[k]]);
    });
    DepthRefinementReport total;
    const auto start = std::chrono::steady_clock::now();
    for (size_t n = 0; n < refined_index.size(); ++n) {
      const size_t k = refined_index[n];
      const Frame& frame = all_frames[registered[k]];
      DepthRefinementReport r;
      const cv::Mat refined = refiner.RefineFrame(k, &r);
      WriteDepthPng((out_dir / (frame.stem + ".png")).string(), refined,
                    rig.depth_scale);
      total += r;
      char line[256];
      std::snprintf(line, sizeof(line),
                    "[%zu/%zu] %s: fused %d, removed inconsistent %zu, no "
                    "surface %zu, floating %zu of %zu (%.2f s)",
                    n + 1, refined_index.size(), frame.stem.c_str(),
                    r.num_fused_frames, r.num_removed_inconsistent,
                    r.num_removed_no_surface, r.num_removed_floating,
                    r.num_valid_input, r.fusion_seconds + r.filter_seconds);
      std::cout << line << std::endl;
    }
    size_t floating_only = 0;
    for (const size_t i : unregistered) {
      cv::Mat depth = row.ReadDepthMetres(all_frames[i]);
      floating_only += RemoveFloatingPixels(
          refiner.rays(), FloatingRadiusOf(noise, o), o.floating_min_neighbors,
          &depth, o.tsdf.num_threads);
      WriteDepthPng((out_dir / (all_frames[i].stem + ".png")).string(), depth,
                    rig.depth_scale);
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
    std::cout << "Frames written: " << refined_index.size() + unregistered.size()
              << " into " << out_dir.string() << "\n"
              << "Valid input pixels: " << total.num_valid_input << "\n"
              << "Removed (fused depth inconsistent): "
              << total.num_removed_inconsistent << "\n"
              << "Removed (no fused surface): " << total.num_removed_no_surface
              << "\n"
              << "Removed (floating): " << total.num_removed_floating << "\n"
              << "Removed (floating, frames not TSDF-refined): " << floating_only
              << "\n"
              << "Not checked (outside fusion depth range): "
              << total.num_unchecked_range << "\n"
              << "Time: " << seconds << " s ("
              << seconds / std::max<size_t>(1, refined_index.size())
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
