// treemorph align_sides --front_semantics F --back_semantics B --output JSON
//
// The initial transformation front_from_back between the two sides (Eqs.
// (5)-(7), merge/initial_transform.h) from the trunks and local grounds both
// sides share (same tree id). Writes JSON (atomically) with the transform,
// the residuals of every correspondence and the rejected (wrong)
// correspondences, also when the estimate fails (status "insufficient" or
// "degenerate"; the command then exits 1).

#include <iomanip>
#include <iostream>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "merge/initial_transform.h"
#include "semantic/semantic_objects.h"

namespace treemorph::cli {
namespace {

int RunAlignSides(int argc, char** argv) {
  return RunGuarded("align_sides", [&] {
    std::string front_path, back_path, output_path;
    InitialTransformOptions o;
    int seed = static_cast<int>(o.seed);
    Options options("align_sides",
                    "Initial transformation front_from_back from the trunks "
                    "and local grounds seen from both sides (Eqs. (5)-(7)), "
                    "with detection of wrong correspondences.");
    options.AddRequired("front_semantics", &front_path,
                        "WORKSPACE/front/semantics.json");
    options.AddRequired("back_semantics", &back_path,
                        "WORKSPACE/back/semantics.json");
    options.AddRequired("output", &output_path,
                        "output JSON (e.g. WORKSPACE/initial_transform.json)");
    options.Add("robust", &o.robust,
                "consensus over minimal sets; reject wrong correspondences");
    options.Add("inlier_distance_m", &o.inlier_distance_m,
                "consensus inlier threshold, axis distance / plane offset (m)");
    options.Add("inlier_angle_deg", &o.inlier_angle_deg,
                "consensus inlier threshold, axis / normal angle (deg)");
    options.Add("outlier_sigma_factor", &o.outlier_sigma_factor,
                "final outlier threshold in noise sigmas");
    options.Add("min_outlier_distance_m", &o.min_outlier_distance_m,
                "lower bound of the final distance threshold (m)");
    options.Add("min_outlier_angle_deg", &o.min_outlier_angle_deg,
                "lower bound of the final angle threshold (deg)");
    options.Add("trunk_axis_weight", &o.trunk_axis_weight, "weight of e1");
    options.Add("ground_normal_weight", &o.ground_normal_weight,
                "weight of e2");
    options.Add("trunk_position_weight", &o.trunk_position_weight,
                "weight of e3 (per metre)");
    options.Add("ground_offset_weight", &o.ground_offset_weight,
                "weight of e4 (per metre)");
    options.Add("use_trellis_plane", &o.use_trellis_plane,
                "the trellis wires' plane of both sides sets the relative "
                "roll (its normal joins the final fit, weighted by its noise)");
    options.Add("use_poles", &o.use_poles,
                "trellis poles of both sides (semantics.json \"poles\") join "
                "the final fit");
    options.Add("pole_axis_weight", &o.pole_axis_weight,
                "weight of a pole's axis rows (per radian)");
    options.Add("pole_position_weight", &o.pole_position_weight,
                "weight of a pole's line distance rows (per metre)");
    options.Add("pole_match_distance_m", &o.pole_match_distance_m,
                "largest distance of matched poles under the trunks' fit");
    options.Add("seed", &seed, "seed of the sampled hypotheses");
    if (!options.Parse(argc, argv)) return 0;
    o.seed = static_cast<uint64_t>(seed);
    o.Check();

    const SideSemantics front = ReadSideSemantics(front_path, "front");
    const SideSemantics back = ReadSideSemantics(back_path, "back");
    const InitialTransformResult r = EstimateInitialTransform(front, back, o);
    WriteStringAtomically(output_path, InitialTransformToJson(r));
    std::cout << "align_sides: " << r.report.ToString() << std::endl;
    std::cout << std::fixed << std::setprecision(2);
    for (const auto& c : r.residuals) {
      std::cout << "align_sides: " << c.kind << " " << c.tree_id << " "
                << c.distance_m * 1000 << " mm " << c.angle_deg << " deg"
                << (c.inlier ? "" : "  REJECTED: " + c.reason) << std::endl;
    }
    std::cout << "align_sides: wrote " << output_path << std::endl;
    if (!r.ok()) {
      std::cerr << "error: " << r.message << std::endl;
      return 1;
    }
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("align_sides",
                           "initial transformation between the two sides from "
                           "trunks and grounds (Eqs. (5)-(7))",
                           RunAlignSides);

}  // namespace treemorph::cli
