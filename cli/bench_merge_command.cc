// treemorph bench_merge [--num_trees N] [--seed S] [--drift 0|1] [options]
//
// The merge benchmark on a synthetic two-sided row with exact ground truth
// (merge/merge_benchmark.h): variants (a) initial transformation only, (b)
// + ICP of the two sides' dense clouds (PCL), (d) + semantic BA, (d0)
// semantic BA without its pre-alignment stage. Prints JSON (per variant the
// trunk misalignment mean/max at the measurement height, the camera ATE of
// the merged row against the truth and the wall time); --output also writes
// it to a file (atomically). Used by scripts/bench_merge.sh.

#include <iostream>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/atomic_file.h"
#include "merge/merge_benchmark.h"

namespace treemorph::cli {
namespace {

int RunBenchMerge(int argc, char** argv) {
  return RunGuarded("bench_merge", [&] {
    MergeBenchmarkOptions o;
    o.scene.surface_points_per_frame = 1000;
    int seed = 1, drift_seed = 1;
    std::string output;
    Options options("bench_merge",
                    "Merge benchmark on a synthetic two-sided row: initial "
                    "transformation, + ICP, + semantic BA; prints JSON.");
    options.Add("num_trees", &o.scene.num_trees, "trees in the row");
    options.Add("seed", &seed, "scene seed");
    options.Add("surface_points_per_frame", &o.scene.surface_points_per_frame,
                "dense surface samples per frame (ICP clouds)");
    options.Add("drift", &o.drift, "inject drift into the back side");
    options.Add("drift_yaw_deg_per_10m", &o.drift_options.yaw_deg_per_10m,
                "injected heading drift (deg per 10 m)");
    options.Add("drift_walk_sigma_m_per_sqrt_m",
                &o.drift_options.walk_sigma_m_per_sqrt_m,
                "injected translation random walk (m per sqrt(m))");
    options.Add("drift_seed", &drift_seed, "seed of the random walk");
    options.Add("presolve_sides", &o.presolve_sides,
                "adjust each side alone (Eq. (2)) before merging");
    options.Add("icp", &o.run_icp, "run variant (b)");
    options.Add("icp_max_correspondence_distance_m",
                &o.icp.max_correspondence_distance_m,
                "ICP correspondence cut-off (m)");
    options.Add("icp_voxel_size_m", &o.icp.voxel_size_m,
                "voxel grid of the ICP clouds (m)");
    options.Add("without_prealignment", &o.run_without_prealignment,
                "also run variant (d0): Eq. (9) without pre-alignment");
    options.Add("max_num_iterations", &o.semantic_ba.max_num_iterations,
                "semantic BA: LM iterations of the Eq. (9) solve");
    options.Add("prealignment_max_num_iterations",
                &o.semantic_ba.prealignment_max_num_iterations,
                "semantic BA: LM iterations of the pre-alignment");
    options.Add("frame_point_correlation",
                &o.semantic_ba.frame_point_correlation,
                "semantic BA: intra-frame correlation of the annotated "
                "points (0, the default: Eq. (9) as printed; negative: estimated)");
    options.Add("num_threads", &o.semantic_ba.num_threads, "Ceres threads");
    options.Add("output", &output, "also write the JSON here");
    if (!options.Parse(argc, argv)) return 0;
    if (seed < 0 || drift_seed < 0) {
      throw std::invalid_argument("--seed and --drift_seed must be >= 0");
    }
    o.scene.seed = static_cast<uint64_t>(seed);
    o.drift_options.seed = static_cast<uint64_t>(drift_seed);
    const MergeBenchmarkResult r = RunMergeBenchmark(o);
    const std::string json = MergeBenchmarkToJson(o, r);
    if (!output.empty()) WriteStringAtomically(output, json);
    std::cout << json;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("bench_merge",
                           "merge benchmark on a synthetic two-sided row "
                           "(initial transformation, ICP, semantic BA)",
                           RunBenchMerge);

}  // namespace treemorph::cli
