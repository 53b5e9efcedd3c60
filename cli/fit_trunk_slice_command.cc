// treemorph fit_trunk_slice: the trunk cylinder code (RANSAC + Ceres, no 2D
// terms) on a LiDAR slice (PCD), or on every slice of a folder with
// ground_truth.csv.

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/pcd_io.h"
#include "semantic/trunk_slice.h"

namespace treemorph::cli {
namespace {

nlohmann::json ResultJson(const std::string& input, const TrunkSliceResult& r) {
  nlohmann::json j;
  j["input"] = input;
  j["status"] = r.status;
  j["num_points"] = r.num_points;
  if (r.status == "ok") {
    j["diameter_m"] = 2.0 * r.cylinder.radius;
    j["radius_m"] = r.cylinder.radius;
    j["axis"] = {r.cylinder.axis.x(), r.cylinder.axis.y(), r.cylinder.axis.z()};
    j["point"] = {r.cylinder.point.x(), r.cylinder.point.y(),
                  r.cylinder.point.z()};
    j["num_inliers"] = r.num_inliers;
    j["rms_distance_m"] = r.rms_distance_m;
  }
  return j;
}

int RunFitTrunkSlice(int argc, char** argv) {
  return RunGuarded("fit_trunk_slice", [&]() {
    std::string input, dir, output;
    TrunkSliceOptions opt;
    Options options("fit_trunk_slice",
                    "Fits a cylinder (RANSAC + robust Ceres refinement) to a "
                    "LiDAR trunk slice and prints its diameter.");
    options.Add("input", &input, "PCD file of one trunk slice");
    options.Add("dir", &dir,
                "instead of --input: folder of slices with ground_truth.csv "
                "(tree_id,dbh_m); prints the error table");
    options.Add("output", &output, "JSON file to write (optional)");
    options.Add("min_radius_m", &opt.ransac.min_radius_m,
                "smallest admissible radius (metres)");
    options.Add("max_radius_m", &opt.ransac.max_radius_m,
                "largest admissible radius (metres)");
    options.Add("inlier_threshold_m", &opt.ransac.inlier_threshold_m,
                "RANSAC inlier distance (metres; about 3 sigma of the "
                "scanner noise / shell thickness)");
    options.Add("loss_scale_m", &opt.refine.loss_scale_m,
                "Huber scale of the refinement (metres)");
    options.Add("normal_radius_m", &opt.normal_radius_m,
                "neighbourhood radius of the PCA normals (metres)");
    options.Add("max_normal_angle_deg", &opt.ransac.max_normal_angle_deg,
                "inlier normals must be within this angle of the surface "
                "normal (degrees; 90 = off)");
    options.Add("max_iterations", &opt.ransac.max_iterations,
                "RANSAC iterations at most");
    if (!options.Parse(argc, argv)) return 0;
    if (input.empty() == dir.empty()) {
      throw std::invalid_argument("give exactly one of --input or --dir");
    }
    opt.Check();
    if (!input.empty()) {
      const PcdCloud cloud = ReadPcd(input);
      const TrunkSliceResult r = FitTrunkSlice(cloud.points, opt);
      if (r.status == "ok") {
        std::printf("%s: diameter %.4f m (%d points, %d inliers, rms %.4f m)\n",
                    input.c_str(), 2.0 * r.cylinder.radius, r.num_points,
                    r.num_inliers, r.rms_distance_m);
      } else {
        std::printf("%s: %s (%d points)\n", input.c_str(), r.status.c_str(),
                    r.num_points);
      }
      if (!output.empty()) {
        WriteStringAtomically(output, ResultJson(input, r).dump(2) + "\n");
      }
      return r.status == "ok" ? 0 : 3;
    }
    const std::vector<LidarSlice> slices = LoadLidarSlices(dir);
    nlohmann::json all = nlohmann::json::array();
    double sum_abs = 0.0, sum_signed = 0.0;
    int measured = 0;
    std::printf(
        "| tree_id | points | dbh_m | estimate_m | error_mm | status |\n"
        "|---|---|---|---|---|---|\n");
    for (const LidarSlice& s : slices) {
      const PcdCloud cloud = ReadPcd(s.pcd_path);
      const TrunkSliceResult r = FitTrunkSlice(cloud.points, opt);
      nlohmann::json j = ResultJson(s.pcd_path, r);
      j["tree_id"] = s.tree_id;
      j["dbh_m"] = s.dbh_m;
      all.push_back(j);
      if (r.status == "ok") {
        const double d = 2.0 * r.cylinder.radius;
        const double e = 1000.0 * (d - s.dbh_m);
        sum_abs += std::abs(e);
        sum_signed += e;
        ++measured;
        std::printf("| %s | %d | %.3f | %.4f | %+.1f | ok |\n",
                    s.tree_id.c_str(), r.num_points, s.dbh_m, d, e);
      } else {
        std::printf("| %s | %d | %.3f | | | %s |\n", s.tree_id.c_str(),
                    r.num_points, s.dbh_m, r.status.c_str());
      }
    }
    if (measured > 0) {
      std::printf(
          "\nmeasured %d/%zu, MAE %.1f mm, mean signed error %+.1f mm\n",
          measured, slices.size(), sum_abs / measured, sum_signed / measured);
    }
    if (!output.empty()) WriteStringAtomically(output, all.dump(2) + "\n");
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("fit_trunk_slice",
                           "cylinder fit (RANSAC + Ceres) of a LiDAR trunk "
                           "slice (PCD): diameter",
                           RunFitTrunkSlice);

}  // namespace treemorph::cli
