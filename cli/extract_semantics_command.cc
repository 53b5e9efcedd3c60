// treemorph extract_semantics --row_path ROW --side front|back
//     --input_path WS/SIDE/metric --output WS/SIDE/semantics.json
//     [--depth_path WS/SIDE/depth_refined] [--report_path REPORT.json]
//     [--measurement_height_m 0.3] [--use_edges 1] [--ground_prior 1]
//     [--num_threads N] [fit options]
//
// The semantic objects of one side (semantic/side_extraction.h): per
// annotated trunk frame a cylinder (RANSAC + 2D edge constraints + Ceres,
// Eq. (4)) in the side's world frame, one cylinder per tree from its frames,
// the local ground per tree (modified RANSAC with the trunk axis prior), the
// annotated depth points for semantic BA. Annotations come from
// ROW/SIDE/annotations, poses from the metric COLMAP model (frames it did not
// register are skipped and counted), depth from --depth_path (16-bit PNGs
// with the frames' stems, `treemorph refine_depth`) or the row's raw depth.
// Writes --output (SideSemantics, atomically) and, when asked, the report.

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/row_dataset.h"
#include "semantic/depth_refinement.h"
#include "semantic/side_extraction.h"

namespace treemorph::cli {
namespace {
namespace fs = std::filesystem;

int RunExtractSemantics(int argc, char** argv) {
  return RunGuarded("extract_semantics", [&] {
    std::string row_path, side_name, input_path, output_path, depth_path,
        report_path, ground_region = "shape";
    SideExtractionOptions o;
    RowLoadOptions load;
    double depth_sigma_at_1m_m = 0.0;
    double sigma_disparity_px = 0.1;
    int seed = static_cast<int>(o.trunk.ransac.seed);
    Options options(
        "extract_semantics",
        "Trunk cylinders (Eq. (4)) and local ground planes (modified RANSAC) "
        "of one side from its annotations, metric poses and depth; writes "
        "WORKSPACE/SIDE/semantics.json for align_sides and semantic_ba.");
    options.AddRowOptions(&row_path, &load);
    options.AddRequired("side", &side_name, "front or back");
    std::string annotations_path;
    options.Add("annotations_path", &annotations_path,
                "LabelMe folder of the side (default ROW/SIDE/annotations; "
                "the automatic path's is WS/SIDE/annotations_auto)");
    options.AddRequired("input_path", &input_path,
                        "metric COLMAP model of the side (WORKSPACE/SIDE/"
                        "metric)");
    options.AddRequired("output", &output_path,
                        "semantics JSON (WORKSPACE/SIDE/semantics.json)");
    options.Add("depth_path", &depth_path,
                "refined depth folder (treemorph refine_depth); default: the "
                "row's raw depth");
    options.Add("report_path", &report_path,
                "report JSON (per frame and tree; optional)");
    options.Add("measurement_height_m", &o.measurement_height_m,
                "trunk point: this far along the axis above the local ground");
    options.Add("use_edges", &o.trunk.use_2d_constraints,
                "2D boundary-line constraints of Eq. (4) (0: depth only)");
    options.Add("ground_prior", &o.use_ground_prior,
                "modified RANSAC with the trunk-axis prior (0: plain RANSAC)");
    options.Add("ground_region", &ground_region,
                "shape (inside the ground shape) or frame (whole frame)");
    options.Add("neighbor_masks", &o.use_neighbor_masks,
                "mask trunk points with the polygons of frames c-1 / c+1");
    options.Add("foreground_gate", &o.foreground_gate,
                "drop polygon depth pixels far behind the trunk's front");
    options.Add("normal_half_window_px", &o.trunk.normal_half_window_px,
                "half window of the depth normal fit (px)");
    options.Add("max_neighbor_gap", &o.max_neighbor_gap,
                "search this many frames for a neighbour polygon");
    options.Add("depth_sigma_at_1m_m", &depth_sigma_at_1m_m,
                "depth noise at 1 m (sigma grows with z^2); 0: from the rig "
                "(sigma_disparity_px / (f b)) or the fit's default");
    options.Add("sigma_disparity_px", &sigma_disparity_px,
                "stereo disparity noise for the rig-derived depth noise");
    options.Add("inlier_sigmas", &o.trunk.inlier_sigmas,
                "trunk RANSAC inlier threshold in depth sigmas");
    options.Add("edge_sigma_px", &o.trunk.edge_sigma_px,
                "boundary line localisation noise (px)");
    options.Add("depth_effective_samples", &o.trunk.depth_effective_samples,
                "effective independent depth samples of a trunk cloud");
    options.Add("edge_margin_fraction", &o.trunk.edge_margin_fraction,
                "with edges: drop depth pixels this close to a boundary");
    options.Add("min_radius_m", &o.trunk.ransac.min_radius_m,
                "trunk radius lower limit");
    options.Add("max_radius_m", &o.trunk.ransac.max_radius_m,
                "trunk radius upper limit");
    options.Add("joint_refit", &o.joint_refit,
                "one Eq. (4) refit over all kept frames of a tree (0: median)");
    options.Add("ground_prior_from_frame", &o.ground_prior_from_frame,
                "ground prior: nearest frame fit's axis (default: tree axis)");
    options.Add("max_frame_radius_deviation", &o.max_frame_radius_deviation,
                "combination: relative radius deviation from the median");
    options.Add("max_frame_axis_offset_m", &o.max_frame_axis_offset_m,
                "combination: axis offset from the median crossing point");
    options.Add("ground_inlier_threshold_m", &o.ground.inlier_threshold_m,
                "ground RANSAC inlier threshold (raised to the noise)");
    options.Add("ground_t_s_m", &o.ground.boundary_threshold_m,
                "t_s: boundary threshold of the modified RANSAC");
    options.Add("ground_max_axis_angle_deg", &o.ground.max_axis_angle_deg,
                "modified RANSAC: normal within this of the trunk axis");
    options.Add("ground_max_axis_distance_m", &o.ground_max_axis_distance_m,
                "ground points within this of the trunk axis");
    options.Add("ground_noise_sigmas", &o.ground_noise_sigmas,
                "ground thresholds at least this x depth noise");
    options.Add("max_observation_points", &o.max_observation_points,
                "annotated depth points kept per frame and object");
    options.Add("detect_poles", &o.detect_poles,
                "find trellis poles along the trunk line (for the sides' "
                "relative tilt in align_sides)");
    options.Add("detect_trellis_plane", &o.detect_trellis_plane,
                "fit the vertical plane of the trellis wires (for the sides' "
                "relative roll in align_sides)");
    options.Add("pole_frame_stride", &o.pole_frame_stride,
                "poles and trellis plane: every n-th registered frame's depth");
    options.Add("pole_pixel_stride", &o.pole_pixel_stride,
                "poles and trellis plane: every n-th pixel of it");
    options.Add("pole_max_points", &o.pole_max_points,
                "poles and trellis plane: at most this many depth points "
                "(the frame stride grows on long rows)");
    options.Add("pole_min_length_m", &o.poles.min_length_m,
                "shortest pole (inlier extent along its axis)");
    options.Add("pole_max_radius_m", &o.poles.max_radius_m,
                "largest pole radius");
    options.Add("seed", &seed, "RANSAC seed");
    options.Add("num_threads", &o.num_threads, "worker threads (frames)");
    if (!options.Parse(argc, argv)) return 0;
    const Side side = ParseSide(side_name);
    o.trunk.ransac.seed = static_cast<unsigned int>(seed);
    o.ground.seed = static_cast<unsigned int>(seed) + 2;
    if (ground_region == "shape") {
      o.ground_region = GroundRegion::kShape;
    } else if (ground_region == "frame") {
      o.ground_region = GroundRegion::kFrame;
    } else {
      throw std::invalid_argument("--ground_region must be shape or frame");
    }
    if (!(sigma_disparity_px > 0)) {
      throw std::invalid_argument("--sigma_disparity_px must be > 0");
    }
    if (depth_sigma_at_1m_m < 0) {
      throw std::invalid_argument("--depth_sigma_at_1m_m must be >= 0");
    }

    if (ParseSide(side_name) == Side::kFront) {
      load.front_annotation_dir = annotations_path;
    } else {
      load.back_annotation_dir = annotations_path;
    }
    const RowDataset row = RowDataset::Load(row_path, load);
    const Rig& rig = row.rig();
    std::string noise_source = "option";
    if (depth_sigma_at_1m_m > 0) {
      o.trunk.depth_sigma_at_1m_m = depth_sigma_at_1m_m;
    } else if (rig.stereo_baseline_m && *rig.stereo_baseline_m > 0) {
      o.trunk.depth_sigma_at_1m_m =
          DepthNoiseModel::FromRig(rig, sigma_disparity_px).SigmaZ(1.0);
      noise_source = "rig stereo baseline";
    } else {
      noise_source = "default";
    }
    o.Check();

    const Reconstruction model = ReadModel(input_path);
    const SideExtractionInput in =
        SideExtractionInputFromRow(row, side, model, input_path, depth_path);

    std::cout << "extract_semantics: " << in.side << ": " << in.frames.size()
              << " frames, " << model.images.size()
              << " registered in the model; depth "
              << (depth_path.empty() ? "raw" : depth_path) << "; depth noise "
              << o.trunk.depth_sigma_at_1m_m * 1000 << " mm at 1 m ("
              << noise_source << "); 2D constraints "
              << (o.trunk.use_2d_constraints ? "on" : "off") << ", ground "
              << (o.use_ground_prior ? "modified" : "plain") << " RANSAC"
              << std::endl;
    const SideExtractionResult r = ExtractSideSemantics(in, o);

    for (const TreeExtraction& t : r.trees) {
      char line[512];
      const int frames_total = static_cast<int>(t.frames.size());
      std::string trunk = "trunk " + t.trunk_status;
      if (t.has_cylinder) {
        char buf[128];
        std::snprintf(buf, sizeof(buf), "diameter %.1f mm",
                      2000.0 * t.cylinder.radius);
        trunk = buf;
      }
      std::string ground = "ground " + t.ground_status;
      if (t.ground_status == "ok" && t.ground_tilt_deg >= 0) {
        char buf[128];
        std::snprintf(buf, sizeof(buf), "ground tilt %.2f deg to the axis",
                      t.ground_tilt_deg);
        ground = buf;
      } else if (t.ground_status == "ok") {
        ground = "ground ok";
      }
      std::snprintf(line, sizeof(line),
                    "extract_semantics: %s: %d/%d frames, %s, %s",
                    t.tree_id.c_str(), t.frames_used, frames_total,
                    trunk.c_str(), ground.c_str());
      std::cout << line << std::endl;
    }
    std::string skipped;
    for (const auto& [k, v] : r.skipped) {
      skipped += (skipped.empty() ? "" : ", ") + k + " " + std::to_string(v);
    }
    std::cout << "extract_semantics: " << r.num_annotated
              << " annotated frames; not used: "
              << (skipped.empty() ? "none" : skipped)
              << "; missing neighbour masks " << r.missing_neighbor_masks
              << std::endl;
    if (o.detect_poles) {
      std::cout << "extract_semantics: trellis poles: "
                << r.semantics.poles.size() << " found ("
                << r.poles.num_candidates << " candidates";
      for (const auto& [k, v] : r.poles.rejected) {
        std::cout << ", " << k << " " << v;
      }
      std::cout << ")";
      if (!r.poles.message.empty()) std::cout << ": " << r.poles.message;
      std::cout << std::endl;
      for (const PoleObject& p : r.semantics.poles) {
        std::cout << "  " << p.id << ": diameter "
                  << 2000 * p.cylinder.radius << " mm, "
                  << p.height_max - p.height_min << " m seen, "
                  << p.num_inliers << " points, rms " << 1000 * p.rms_m
                  << " mm" << std::endl;
      }
    }

    if (o.detect_trellis_plane) {
      const TrellisPlane& t = r.trellis;
      std::cout << "extract_semantics: trellis plane: ";
      if (t.found) {
        std::cout << t.num_wire_points << " wire points over "
                  << t.along_span_m << " m x " << t.height_span_m
                  << " m, rms " << 1000 * t.rms_m << " mm, tilt sigma "
                  << 1000 * t.tilt_sigma_rad << " mrad";
      } else {
        std::cout << "none (" << t.message << ")";
      }
      std::cout << std::endl;
    }

    for (const std::string& p : {output_path, report_path}) {
      if (p.empty()) continue;
      const fs::path parent = fs::path(p).parent_path();
      std::error_code ec;
      if (!parent.empty()) fs::create_directories(parent, ec);
    }
    WriteSideSemantics(output_path, r.semantics);
    std::cout << "extract_semantics: wrote " << output_path;
    if (!report_path.empty()) {
      WriteStringAtomically(report_path, SideExtractionReportJson(r, o));
      std::cout << " and " << report_path;
    }
    std::cout << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("extract_semantics",
                           "trunk cylinders and local grounds of one side "
                           "(Eqs. (3)-(4)) -> WORKSPACE/SIDE/semantics.json",
                           RunExtractSemantics);

}  // namespace treemorph::cli
