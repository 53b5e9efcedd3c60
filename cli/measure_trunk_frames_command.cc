// treemorph measure_trunk_frames: per-frame trunk diameters of a trunk frame
// set (cylinder fit of Eq. (4), one frame at a time).

#include <cstdio>
#include <iostream>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/atomic_file.h"
#include "colmap_ext/trunk_frame_set.h"
#include "semantic/trunk_frame_measure.h"

namespace treemorph::cli {
namespace {

void PrintStats(const char* name, const DiameterErrorStats& s) {
  std::printf(
      "  %-22s measured %d/%d  MAE %.2f mm  median %.2f mm  max %.2f mm  "
      "bias %+.2f mm\n",
      name, s.num_measured, s.num_frames, s.mae_mm, s.median_abs_mm,
      s.max_abs_mm, s.mean_signed_mm);
}

int RunMeasureTrunkFrames(int argc, char** argv) {
  return RunGuarded("measure_trunk_frames", [&]() {
    std::string frames_dir, output;
    bool no_edges = false;
    bool verbose = false;
    TrunkFitOptions fit;
    Options options("measure_trunk_frames",
                    "Fits the trunk cylinder (Eq. (4): depth + 2D boundary "
                    "lines) in each annotated frame of a trunk frame set and "
                    "writes frame,tree_id,trunk_diameter_m,status.");
    options.AddRequired("frames", &frames_dir,
                        "trunk frame set folder (rig.json, color/, depth/, "
                        "annotations/, optional ground_truth.csv)");
    options.AddRequired("output", &output, "CSV file to write");
    options.Add("no_edges", &no_edges,
                "write the depth-only fit (no 2D constraints) to the CSV");
    options.Add("min_radius_m", &fit.ransac.min_radius_m,
                "smallest admissible trunk radius (metres)");
    options.Add("max_radius_m", &fit.ransac.max_radius_m,
                "largest admissible trunk radius (metres)");
    options.Add("depth_sigma_at_1m_m", &fit.depth_sigma_at_1m_m,
                "depth noise at 1 m (metres; grows with z^2)");
    options.Add("min_depth_sigma_m", &fit.min_depth_sigma_m,
                "floor of the depth noise (metres)");
    options.Add("depth_effective_samples", &fit.depth_effective_samples,
                "effective number of independent depth measurements in a "
                "trunk cloud (weight of the depth term)");
    options.Add("edge_sigma_px", &fit.edge_sigma_px,
                "edge localisation noise of a boundary line (pixels)");
    options.Add("verbose", &verbose, "print one line per frame");
    if (!options.Parse(argc, argv)) return 0;
    fit.Check();
    const TrunkFrameSet set = TrunkFrameSet::Load(frames_dir);
    std::printf("measure_trunk_frames: %zu frames in %s\n", set.frames().size(),
                frames_dir.c_str());
    const auto measurements =
        MeasureTrunkFrames(set, fit, [&](const TrunkFrameMeasurement& m) {
          if (!verbose) return;
          auto fmt = [](const TrunkFitResult& r) {
            char buf[64];
            if (r.status == TrunkFitStatus::kOk) {
              std::snprintf(buf, sizeof(buf), "%.1f", 1000 * r.diameter_m());
            } else {
              std::snprintf(buf, sizeof(buf), "%s",
                            TrunkFitStatusName(r.status));
            }
            return std::string(buf);
          };
          std::printf(
              "  %s tree %s  full %s mm  depth-only %s mm  plain %.1f mm  "
              "gt %.1f mm  (pts %d, inl %d, rms %.1f mm, lines %.2f/%.2f px, "
              "shift %.1f px, polygon %.1f-%.1f, lines %.1f-%.1f)\n",
              m.frame.c_str(), m.tree_id.c_str(), fmt(m.full).c_str(),
              fmt(m.depth_only).c_str(), m.plain_m ? 1000 * *m.plain_m : -1.0,
              m.ground_truth_m ? 1000 * *m.ground_truth_m : -1.0,
              m.full.num_points, m.full.num_inliers,
              1000 * m.full.rms_distance_m, m.full.left_line_residual_px,
              m.full.right_line_residual_px, m.full.registration_shift_px,
              m.full.polygon_left_px, m.full.polygon_right_px,
              m.full.line_left_px, m.full.line_right_px);
        });
    const TrunkMethod method =
        no_edges ? TrunkMethod::kDepthOnly : TrunkMethod::kFull;
    WriteStringAtomically(output, TrunkMeasurementsCsv(measurements, method));
    int ok = 0;
    for (const auto& m : measurements) ok += MethodDiameter(m, method) ? 1 : 0;
    std::printf("wrote %s: %zu frames, %d measured (%s)\n", output.c_str(),
                measurements.size(), ok,
                no_edges ? "depth only" : "depth + 2D constraints");
    if (set.has_ground_truth()) {
      std::printf("error against ground_truth.csv:\n");
      PrintStats("full (depth + 2D)",
                 ComputeDiameterErrors(measurements, TrunkMethod::kFull));
      PrintStats("without 2D constraints",
                 ComputeDiameterErrors(measurements, TrunkMethod::kDepthOnly));
      PrintStats("plain width x depth",
                 ComputeDiameterErrors(measurements, TrunkMethod::kPlain));
    }
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("measure_trunk_frames",
                           "trunk diameter per annotated frame of a trunk "
                           "frame set (cylinder fit, Eq. (4))",
                           RunMeasureTrunkFrames);

}  // namespace treemorph::cli
