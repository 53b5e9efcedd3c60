// treemorph depth_ba: metric scale + depth-aware bundle adjustment (Eq. (2))
// of one side's stock COLMAP model.

#include <filesystem>
#include <iomanip>
#include <iostream>
#include <map>
#include <set>
#include <nlohmann/json.hpp>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/atomic_file.h"
#include "colmap_ext/depth_ba.h"
#include "colmap_ext/error.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/row_dataset.h"
#include "colmap_ext/row_model.h"

namespace treemorph::cli {
namespace {

namespace fs = std::filesystem;

// Which frames took which path: the odometry (fast path), COLMAP's
// image_registrator (frames the odometry could not place) or the mapper
// (stock path), and those in no model.
nlohmann::json SfmPathReport(const std::string& sfm,
                             const std::string& sfm_report_path,
                             const Reconstruction& rec, size_t num_frames) {
  nlohmann::json j;
  j["path"] = sfm;
  const size_t in_model = rec.images.size();
  j["num_frames"] = num_frames;
  j["num_not_registered"] = num_frames > in_model ? num_frames - in_model : 0;
  if (sfm == "stock") {
    j["num_registered_by_mapper"] = in_model;
    return j;
  }
  if (sfm_report_path.empty()) {
    throw std::invalid_argument("--sfm fast needs --sfm_report_path");
  }
  nlohmann::json r;
  try {
    r = nlohmann::json::parse(ReadFileToString(sfm_report_path));
  } catch (const nlohmann::json::exception& e) {
    throw InputError(sfm_report_path, std::string("not JSON: ") + e.what());
  }
  std::set<std::string> unplaced;
  for (const auto& name : r.value("unplaced_frames", nlohmann::json::array())) {
    unplaced.insert(name.get<std::string>());
  }
  size_t by_registrator = 0;
  for (const ModelImage& image : rec.images) by_registrator += unplaced.count(image.name);
  j["num_placed_by_odometry"] = in_model - by_registrator;
  j["num_registered_by_image_registrator"] = by_registrator;
  j["frame_paths"] = r.value("frame_paths", nlohmann::json::object());
  j["num_pairs_verified"] = r.value("num_pairs_verified", 0);
  j["rgbd_sfm_time_s"] = r.value("time_s", nlohmann::json::object());
  return j;
}

int RunDepthBa(int argc, char** argv) {
  std::string row_path, side_name, input_path, output_path, report_path;
  std::string output_type = "BIN";
  RowLoadOptions load;
  bool skip_ba = false;
  std::string scale_method = "robust";
  std::string sfm = "stock", sfm_report_path;
  DepthObservationOptions obs_options;
  DepthBundleAdjustmentOptions ba_options;
  Options options("depth_ba",
                  "Makes one side's COLMAP model metric (median depth ratio, "
                  "then a robust scale fit) and refines it with the "
                  "depth-aware bundle adjustment of Eq. (2): reprojection "
                  "error E_o plus the depth term E_i in the rig's IR camera, "
                  "each under a Huber loss.");
  options.AddRowOptions(&row_path, &load);
  options.AddRequired("side", &side_name, "front or back");
  options.AddRequired("input_path", &input_path, "stock COLMAP model of that side (bin or txt)");
  options.AddRequired("output_path", &output_path, "folder for the metric model");
  options.Add("output_type", &output_type, "BIN or TXT");
  options.Add("report_path", &report_path, "optional JSON report");
  options.Add("scale_method", &scale_method,
              "median (median depth ratio only) or robust (median, then a "
              "Huber fit of the back-projected keypoints)");
  options.Add("sfm", &sfm,
              "the path that made the input model, for the report: fast "
              "(treemorph rgbd_sfm + colmap point_triangulator / "
              "image_registrator) or stock (COLMAP's mapper)");
  options.Add("sfm_report_path", &sfm_report_path,
              "fast path: rgbd_sfm's report, to count which frames took "
              "which path");
  options.Add("skip_ba", &skip_ba,
              "1: only apply the metric scale (benchmark baseline)");
  options.Add("min_depth_m", &obs_options.min_depth_m, "nearest valid depth");
  options.Add("max_depth_m", &obs_options.max_depth_m, "farthest valid depth");
  options.Add("flying_pixel_rel_threshold", &obs_options.flying_pixel_rel_threshold,
              "a keypoint whose 3x3 depth neighbourhood spans more than this "
              "fraction of its depth is a flying pixel and gets no depth term");
  options.Add("huber_reprojection_px", &ba_options.huber_reprojection_px,
              "Huber threshold of E_o (colour pixels)");
  options.Add("huber_depth_px", &ba_options.huber_depth_px,
              "Huber threshold of E_i (IR pixels)");
  options.Add("depth_weight", &ba_options.depth_weight, "weight of E_i");
  options.Add("depth_gate_sigmas", &ba_options.depth_gate_sigmas,
              "E_i association gate: drop a depth observation farther than "
              "this x sigma_z from its point's model depth (0 = off)");
  options.Add("depth_gate_min_m", &ba_options.depth_gate_min_m,
              "E_i association gate: at least this (metres)");
  options.Add("sigma_disparity_px", &ba_options.sigma_disparity_px,
              "stereo disparity noise of the gate's sigma_z");
  options.Add("use_depth", &ba_options.use_depth,
              "0: plain reprojection BA after the metric scale");
  options.Add("max_num_iterations", &ba_options.max_num_iterations,
              "Levenberg-Marquardt iterations");
  options.Add("function_tolerance", &ba_options.function_tolerance,
              "Ceres: stop when the cost decreases by less than this "
              "fraction in an iteration");
  options.Add("num_threads", &ba_options.num_threads, "Ceres threads");
  options.Add("print_progress", &ba_options.print_progress, "one line per iteration");
  return RunGuarded("depth_ba", [&]() -> int {
    if (!options.Parse(argc, argv)) return 0;
    obs_options.Check();
    ba_options.Check();
    if (scale_method != "median" && scale_method != "robust") {
      throw std::invalid_argument("--scale_method must be median or robust");
    }
    if (sfm != "fast" && sfm != "stock") {
      throw std::invalid_argument("--sfm must be fast or stock");
    }
    if (output_type != "BIN" && output_type != "TXT") {
      throw std::invalid_argument("--output_type must be BIN or TXT");
    }
    const Side side = ParseSide(side_name);
    const RowDataset row = RowDataset::Load(row_path, load);
    Reconstruction rec = ReadModel(input_path);
    if (rec.images.size() < 3) {
      throw InputError(input_path,
                       "model has " + std::to_string(rec.images.size()) +
                           " registered images; depth_ba needs at least 3");
    }
    // Read (and reject a malformed rgbd_sfm report) before the adjustment;
    // the model's image names do not change in it.
    const nlohmann::json sfm_paths =
        SfmPathReport(sfm, sfm_report_path, rec, row.frames(side).size());
    size_t unknown = 0;
    const DepthProvider depth = RowDepthProvider(row, side, &unknown);
    std::cout << "depth_ba: " << rec.images.size() << " images, "
              << rec.points3D.size() << " points" << std::endl;
    DepthObservationStats stats;
    const std::vector<DepthObservation> obs =
        CollectDepthObservations(rec, row.rig(), depth, obs_options, &stats);
    if (unknown > 0) {
      throw InputError(input_path, std::to_string(unknown) +
                                       " model images are not frames of " +
                                       row.SideDir(side));
    }
    std::cout << "depth_ba: keypoints with depth " << stats.num_used << " of "
              << stats.num_keypoints_with_point3D << " (invalid "
              << stats.num_invalid << ", flying " << stats.num_flying
              << ", images without depth " << stats.num_images_without_depth
              << ")" << std::endl;
    MetricScaleReport scale = EstimateMetricScale(rec, obs);
    if (scale_method == "median") {
      scale.world_metric_from_world_model = Sim3d();
      scale.world_metric_from_world_model.scale = scale.median_ratio;
    }
    ApplySimilarity(scale.world_metric_from_world_model, &rec);
    std::cout << std::setprecision(6) << "depth_ba: metric scale "
              << scale.world_metric_from_world_model.scale
              << " (median depth ratio " << scale.median_ratio << ", "
              << scale.num_alignment_inliers << " inliers, rms "
              << scale.alignment_rms_m << " m)" << std::endl;
    // With --skip_ba the adjustment only evaluates the scaled model.
    if (skip_ba) ba_options.max_num_iterations = 0;
    DepthBundleAdjustmentReport report =
        DepthBundleAdjust(row.rig(), obs, ba_options, &rec);
    report.num_depth_rejected = stats.num_invalid + stats.num_flying;
    std::cout << report.ToString() << std::endl;
    WriteModel(output_path, rec,
               output_type == "BIN" ? ModelFormat::kBinary : ModelFormat::kText);
    if (!report_path.empty()) {
      nlohmann::json j;
      j["scale_applied"] = scale.world_metric_from_world_model.scale;
      j["median_depth_ratio"] = scale.median_ratio;
      j["num_images"] = report.num_images;
      j["num_points"] = report.num_points;
      j["num_reprojection_residuals"] = report.num_reprojection_residuals;
      j["num_depth_residuals"] = report.num_depth_residuals;
      j["num_depth_rejected"] = report.num_depth_rejected;
      j["num_depth_gated"] = report.num_depth_gated;
      j["num_depth_invalid"] = stats.num_invalid;
      j["num_depth_flying"] = stats.num_flying;
      j["depth_residual_kind"] = report.depth_residual_kind;
      j["rms_reprojection_px_initial"] = report.rms_reprojection_px_initial;
      j["rms_reprojection_px"] = report.rms_reprojection_px;
      j["rms_depth_px_initial"] = report.rms_depth_px_initial;
      j["rms_depth_px"] = report.rms_depth_px;
      j["rms_depth_m_initial"] = report.rms_depth_m_initial;
      j["rms_depth_m"] = report.rms_depth_m;
      j["iterations"] = report.num_iterations;
      j["converged"] = report.converged;
      j["time_s"] = report.time_s;
      j["sfm"] = sfm_paths;
      WriteStringAtomically(report_path, j.dump(2) + "\n");
    }
    std::cout << "depth_ba: wrote " << output_path << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("depth_ba",
                           "metric scale + depth-aware bundle adjustment of "
                           "one side (Eq. (2))",
                           RunDepthBa);

}  // namespace treemorph::cli
