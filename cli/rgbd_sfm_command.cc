// treemorph rgbd_sfm: the fast single-side path (colmap_ext/rgbd_sfm.h).
// Poses from the side's depth, pairs from the poses, guided matches into the
// side's COLMAP database, and the posed model for colmap point_triangulator.

#include <filesystem>
#include <iomanip>
#include <iostream>
#include <map>
#include <sstream>
#include <nlohmann/json.hpp>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/rgbd_sfm.h"
#include "colmap_ext/row_dataset.h"

namespace treemorph::cli {
namespace {

namespace fs = std::filesystem;

// Exit code when too few frames could be placed: the caller falls back to the
// stock path (scripts/reconstruct_side.sh).
constexpr int kExitNotUsable = 3;

int RunRgbdSfmCommand(int argc, char** argv) {
  std::string row_path, side_name, database_path, output_path, report_path;
  RowLoadOptions load;
  RgbdSfmOptions o;
  Options options(
      "rgbd_sfm",
      "Fast single-side SfM from the row's own depth: RGB-D odometry on the "
      "SIFT keypoints already in DATABASE (colmap feature_extractor), image "
      "pairs from the poses and the frames' overlap, matching guided by the "
      "predicted poses, verified by P3P RANSAC; writes the matches and "
      "two-view geometries into the database (one transaction) and the posed "
      "model without points to OUTPUT_PATH, for colmap point_triangulator. "
      "Exit code 3 when fewer than --min_placed_fraction of the frames could "
      "be placed (the caller falls back to stock SfM).");
  options.AddRowOptions(&row_path, &load);
  options.AddRequired("side", &side_name, "front or back");
  options.AddRequired("database_path", &database_path,
                      "the side's COLMAP database with SIFT features");
  options.AddRequired("output_path", &output_path,
                      "folder for the posed model (COLMAP TXT, no points)");
  options.Add("report_path", &report_path, "optional JSON report");
  options.Add("num_threads", &o.num_threads, "threads for the pair matching");
  options.Add("track_radius_px", &o.odometry.track_radius_px,
              "odometry: search radius around the constant-velocity prediction");
  options.Add("refine_radius_px", &o.odometry.refine_radius_px,
              "odometry: search radius of the window refinement");
  options.Add("min_track_inliers", &o.odometry.min_num_inliers,
              "odometry: inliers needed to place a frame");
  options.Add("min_overlap", &o.pairs.min_overlap,
              "pairs: share of a frame's surface the other must see");
  std::string offsets;
  options.Add("sequential_offsets", &offsets,
              "pairs: comma-separated frame offsets of the sequential pairs "
              "(default 1,2,3,4,6,8)");
  options.Add("num_loop_pairs", &o.pairs.num_loop_pairs,
              "pairs: non-sequential partners per frame (other pass)");
  options.Add("num_far_pairs", &o.pairs.num_far_pairs,
              "pairs: partners per frame among frames far in time (the "
              "other pass)");
  options.Add("far_min_offset", &o.pairs.far_min_offset,
              "pairs: frames at least this far apart in time are far");
  options.Add("far_min_overlap", &o.pairs.far_min_overlap,
              "pairs: overlap a far pair needs");
  options.Add("max_centre_distance_m", &o.pairs.max_centre_distance_m,
              "pairs: farthest camera centres of a non-sequential pair");
  options.Add("pair_radius_base_px", &o.pair_radius_base_px,
              "matching: search radius of a pair one frame apart");
  options.Add("pair_radius_per_frame_px", &o.pair_radius_per_frame_px,
              "matching: radius growth per frame of time between the pair");
  options.Add("pair_radius_max_px", &o.pair_radius_max_px,
              "matching: largest radius (also non-sequential pairs)");
  options.Add("max_ratio", &o.matching.max_ratio, "Lowe's ratio test");
  options.Add("ratio_margin_px", &o.matching.ratio_margin_px,
              "the ratio test's second best is sought this much beyond the "
              "search radius");
  options.Add("max_error_px", &o.verification.max_error_px,
              "verification: inlier reprojection / Sampson bound");
  options.Add("min_num_inliers", &o.verification.min_num_inliers,
              "verification: inliers of a stored pair");
  options.Add("fallback_neighbours", &o.fallback_neighbours,
              "unplaced frames: neighbours in time matched exhaustively");
  options.Add("min_placed_fraction", &o.min_placed_fraction,
              "below this share of placed frames: exit code 3");
  options.Add("depth_bracket_radius_px", &o.depth_bracket_radius_px,
              "keypoints without depth are searched along the epipolar "
              "segment between the valid depths this close to them (0 = "
              "only keypoints with depth are matched)");
  options.Add("min_depth_m", &o.depth.min_depth_m, "nearest valid depth");
  options.Add("max_depth_m", &o.depth.max_depth_m, "farthest valid depth");
  return RunGuarded("rgbd_sfm", [&]() -> int {
    if (!options.Parse(argc, argv)) return 0;
    if (!offsets.empty()) {
      o.pairs.sequential_offsets.clear();
      std::stringstream ss(offsets);
      std::string item;
      while (std::getline(ss, item, ',')) {
        try {
          o.pairs.sequential_offsets.push_back(std::stoi(item));
        } catch (const std::exception&) {
          throw std::invalid_argument("--sequential_offsets: not a number: '" +
                                      item + "'");
        }
      }
    }
    o.odometry.verification.max_error_px = o.verification.max_error_px;
    o.odometry.matching.max_ratio = o.matching.max_ratio;
    o.odometry.matching.ratio_margin_px = o.matching.ratio_margin_px;
    o.Check();
    const Side side = ParseSide(side_name);
    const RowDataset row = RowDataset::Load(row_path, load);
    std::map<std::string, const Frame*> by_name;
    for (const Frame& f : row.frames(side)) {
      by_name[fs::path(f.color_path).filename().string()] = &f;
    }
    const auto t0 = std::chrono::steady_clock::now();
    std::vector<RgbdSfmFrame> frames;
    {
      const Database db(database_path, DatabaseMode::kReadOnly);
      if (db.NumImages() < 3) {
        throw InputError(database_path,
                         "has " + std::to_string(db.NumImages()) +
                             " images; at least 3 are needed");
      }
      frames = LoadRgbdSfmFrames(
          db,
          [&](const std::string& name) -> cv::Mat {
            const auto it = by_name.find(fs::path(name).filename().string());
            if (it == by_name.end()) {
              throw InputError(database_path, "image " + name +
                                                  " is not a frame of " +
                                                  row.SideDir(side));
            }
            if (it->second->depth_path.empty()) return cv::Mat();
            return row.ReadDepthMetres(*it->second);
          },
          o);
    }
    const double seconds_load =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
            .count();
    const RgbdSfmResult result = RunRgbdSfm(frames, row.rig().color, o);

    std::map<std::string, int> paths;
    for (const OdometryFrame& f : result.odometry) ++paths[OdometryPathName(f.path)];
    int selected_sequential = 0;
    for (const SelectedPair& p : result.selected) selected_sequential += p.sequential;
    int sequential = 0, loop = 0, fallback = 0;
    size_t inliers = 0;
    for (const VerifiedImagePair& p : result.verified) {
      (p.fallback ? fallback : p.sequential ? sequential : loop) += 1;
      inliers += p.geometry.inlier_matches.rows();
    }
    const int n = static_cast<int>(frames.size());
    const int placed = n - static_cast<int>(result.unplaced.size());
    std::cout << "rgbd_sfm: " << placed << " of " << n
              << " frames placed by the odometry (tracked "
              << paths["tracked"] << ", relocalised " << paths["relocalised"]
              << "), " << result.unplaced.size() << " unplaced" << std::endl;
    std::cout << "rgbd_sfm: " << result.selected.size() << " pairs selected ("
              << selected_sequential << " sequential, "
              << result.selected.size() - selected_sequential
              << " non-sequential), "
              << result.verified.size() << " verified (" << sequential
              << " sequential, " << loop << " non-sequential, " << fallback
              << " for unplaced frames), " << result.num_pairs_failed
              << " failed; " << inliers << " inlier matches" << std::endl;
    std::cout << std::fixed << std::setprecision(2) << "rgbd_sfm: load "
              << seconds_load << " s, odometry " << result.seconds_odometry
              << " s, pairs " << result.seconds_pairs << " s, matching "
              << result.seconds_matching << " s" << std::endl;
    std::vector<std::string> unplaced_names;
    for (const int u : result.unplaced) unplaced_names.push_back(frames[u].name);
    if (!unplaced_names.empty()) {
      std::string list;
      for (size_t k = 0; k < unplaced_names.size() && k < 20; ++k) {
        list += (k ? ", " : "") + unplaced_names[k];
      }
      if (unplaced_names.size() > 20) list += ", ...";
      std::cout << "rgbd_sfm: warning: the odometry could not place "
                << unplaced_names.size() << " frames (" << list
                << "): they go to colmap image_registrator" << std::endl;
    }

    nlohmann::json j;
    j["num_frames"] = n;
    j["num_placed"] = placed;
    j["frame_paths"] = paths;
    j["unplaced_frames"] = unplaced_names;
    j["num_pairs_selected"] = result.selected.size();
    j["num_pairs_selected_sequential"] = selected_sequential;
    j["num_pairs_verified"] = result.verified.size();
    j["num_pairs_sequential"] = sequential;
    j["num_pairs_non_sequential"] = loop;
    j["num_pairs_fallback"] = fallback;
    j["num_pairs_failed"] = result.num_pairs_failed;
    j["num_inlier_matches"] = inliers;
    j["usable"] = result.usable;
    j["time_s"] = {{"load", seconds_load},
                   {"odometry", result.seconds_odometry},
                   {"pairs", result.seconds_pairs},
                   {"matching", result.seconds_matching}};
    nlohmann::json per_frame = nlohmann::json::array();
    for (int i = 0; i < n; ++i) {
      const OdometryFrame& f = result.odometry[i];
      per_frame.push_back({{"name", frames[i].name},
                           {"path", OdometryPathName(f.path)},
                           {"reference", f.reference >= 0
                                             ? nlohmann::json(frames[f.reference].name)
                                             : nlohmann::json(nullptr)},
                           {"num_inliers", f.num_inliers},
                           {"num_window_points", f.num_window_points},
                           {"window_rms_px", f.window_rms_px}});
    }
    j["frames"] = per_frame;
    // Every tried pair: [i, j, sequential, inliers] (frame indices in name
    // order; inliers 0 = failed), for diagnosing the view graph.
    nlohmann::json pair_list = nlohmann::json::array();
    for (const VerifiedImagePair& p : result.verified) {
      pair_list.push_back({p.i, p.j, p.sequential && !p.fallback,
                           p.geometry.inlier_matches.rows()});
    }
    for (const auto& [a, b] : result.failed) pair_list.push_back({a, b, nullptr, 0});
    j["pairs"] = pair_list;
    if (!report_path.empty()) WriteStringAtomically(report_path, j.dump(2) + "\n");

    if (!result.usable) {
      std::cerr << "error: " << database_path << ": the odometry placed only "
                << placed << " of " << n
                << " frames (too little valid depth?); use the stock path"
                << std::endl;
      return kExitNotUsable;
    }
    {
      Database db(database_path, DatabaseMode::kReadWrite);
      WriteRgbdSfmPairs(db, frames, result);
      const Reconstruction model = OdometryModel(db, frames, result);
      WriteModel(output_path, model, ModelFormat::kText);
    }
    std::cout << "rgbd_sfm: wrote " << output_path << " and the pairs into "
              << database_path << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("rgbd_sfm",
                           "fast single-side SfM: poses from depth, pairs "
                           "from poses, guided matches into the database",
                           RunRgbdSfmCommand);

}  // namespace treemorph::cli
