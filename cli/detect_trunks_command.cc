// treemorph detect_trunks --row_path ROW --workspace WS --side SIDE
//     [--input_path WS/SIDE/metric] [--depth_path WS/SIDE/depth_refined]
//     [--output WS/SIDE/trunk_detections.json]
//
// The trunks of one side found without annotation (semantic/trunk_detection.h):
// near-vertical cylinder segments in the band above the local ground, along
// the row line, with trellis posts told apart. Writes the detections (side
// world frame) for associate_trunks, which numbers the trees along the row
// and draws their LabelMe trunk polygons.

#include <chrono>
#include <filesystem>
#include <iostream>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/error.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/row_dataset.h"
#include "semantic/depth_refinement.h"
#include "colmap_ext/row_model.h"
#include "semantic/trunk_detection.h"

namespace treemorph::cli {
namespace {
namespace fs = std::filesystem;

int RunDetectTrunks(int argc, char** argv) {
  return RunGuarded("detect_trunks", [&] {
    std::string row_path, workspace, side_name, input_path, depth_path,
        output;
    TrunkDetectionOptions o;
    Options options(
        "detect_trunks",
        "Finds one side's trunks without annotation: vertical cylinders in "
        "the band above the local ground along the row line, trellis posts "
        "told apart; writes WS/SIDE/trunk_detections.json.");
    options.AddRequired("row_path", &row_path, "row dataset folder (ROW)");
    options.AddRequired("workspace", &workspace, "row workspace (WS)");
    options.AddRequired("side", &side_name, "front or back");
    options.Add("input_path", &input_path,
                "metric model of the side (default WS/SIDE/metric)");
    options.Add("depth_path", &depth_path,
                "depth folder (default WS/SIDE/depth_refined when it exists, "
                "else the row's raw depth)");
    options.Add("output", &output,
                "detections (default WS/SIDE/trunk_detections.json)");
    options.Add("band_bottom_m", &o.band_bottom_m,
                "bottom of the searched trunk band above the local ground "
                "(above the weeds)");
    options.Add("band_top_m", &o.band_top_m,
                "top of the band (below the lowest foliage)");
    options.Add("min_radius_m", &o.min_radius_m,
                "thinnest trunk (stakes are thinner)");
    options.Add("max_radius_m", &o.max_radius_m, "thickest trunk");
    options.Add("corridor_half_width_m", &o.corridor_half_width_m,
                "stems farther than this from the row line are dropped");
    options.Add("pixel_stride", &o.pixel_stride, "depth pixels sampled");
    double sigma_disparity_px = 0.1;  // as extract_semantics
    options.Add("sigma_disparity_px", &sigma_disparity_px,
                "disparity noise of the depth camera (with rig.json's "
                "stereo_baseline_m: the depth noise a stem's fit is held to)");
    options.Add("max_points", &o.max_points, "depth points read at most");
    if (!options.Parse(argc, argv)) return 0;
    const auto t0 = std::chrono::steady_clock::now();
    o.Check();
    const Side side = ParseSide(side_name);
    const fs::path ws = workspace;
    const fs::path side_ws = ws / SideName(side);
    if (input_path.empty()) input_path = (side_ws / "metric").string();
    if (depth_path.empty() && fs::is_directory(side_ws / "depth_refined")) {
      depth_path = (side_ws / "depth_refined").string();
    }
    if (output.empty()) output = (side_ws / "trunk_detections.json").string();
    RowLoadOptions load;
    load.allow_missing_depth = true;
    const RowDataset row = RowDataset::Load(row_path, load);
    const Rig& rig = row.rig();
    if (rig.stereo_baseline_m && *rig.stereo_baseline_m > 0) {
      o.depth_sigma_at_1m_m =
          DepthNoiseModel::FromRig(rig, sigma_disparity_px).SigmaZ(1.0);
    }
    RequireInput(fs::is_directory(input_path), input_path,
                 "metric model not found (run reconstruct_" +
                     std::string(SideName(side)) + " first)");
    const Reconstruction model = ReadModel(input_path);
    const std::vector<Frame>& frames = row.frames(side);
    const std::vector<std::optional<Rigid3d>> poses =
        FramePosesFromModel(frames, model, input_path);
    if (!depth_path.empty()) {
      RequireInput(fs::is_directory(depth_path), depth_path,
                   "depth folder not found");
    }
    TrunkDetectionInput in;
    in.camera = rig.color;
    for (size_t i = 0; i < frames.size(); ++i) {
      in.frames.push_back({frames[i].stem, poses[i]});
    }
    in.load_depth = [&](size_t i) -> cv::Mat {
      if (!depth_path.empty()) {
        const fs::path p = fs::path(depth_path) / (frames[i].stem + ".png");
        if (!fs::exists(p)) return cv::Mat();
        return ReadDepthPng(p.string(), rig.depth_scale,
                            cv::Size(rig.color.width, rig.color.height));
      }
      if (frames[i].depth_path.empty()) return cv::Mat();
      return row.ReadDepthMetres(frames[i]);
    };
    SideTrunkDetections d;
    d.side = SideName(side);
    d.stems = DetectTrunks(in, o, &d.report);
    d.up = d.report.up;
    d.row_direction = d.report.row_direction;
    d.origin = d.report.origin;
    WriteTrunkDetections(output, d);
    int trunks = 0, posts = 0;
    for (const DetectedStem& s : d.stems) {
      (s.kind == StemKind::kPost ? posts : trunks)++;
    }
    const double secs = std::chrono::duration<double>(
                            std::chrono::steady_clock::now() - t0)
                            .count();
    std::cout << "detect_trunks: " << d.side << ": " << trunks << " trunks, "
              << posts << " posts from " << d.report.num_frames_used
              << " frames (" << d.report.num_points << " depth points, "
              << d.report.num_candidates << " stems tried";
    for (const auto& [why, n] : d.report.rejected) {
      std::cout << ", " << n << " " << why;
    }
    std::cout << ") in " << secs << " s";
    if (d.report.num_post_test_undetermined > 0) {
      std::cout << "; warning: " << d.report.num_post_test_undetermined
                << " stem(s) not seen up to " << o.post_min_top_m
                << " m above the ground: posts among them cannot be told "
                   "from trunks (record a raised pass)";
    }
    if (!d.report.message.empty()) std::cout << "; " << d.report.message;
    std::cout << "\n";
    for (const DetectedStem& s : d.stems) {
      std::printf("  %-5s along %7.3f m  across %+.3f m  diameter %5.1f mm  "
                  "%d points, %d slabs, rms %.1f mm\n",
                  StemKindName(s.kind), s.along_row_m, s.across_row_m,
                  2000 * s.cylinder.radius, s.num_points, s.num_slabs,
                  1000 * s.rms_m);
    }
    std::cout << "wrote " << output << std::endl;
    return trunks > 0 ? 0 : 3;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("detect_trunks",
                           "trunks of one side found without annotation",
                           RunDetectTrunks);

}  // namespace treemorph::cli
