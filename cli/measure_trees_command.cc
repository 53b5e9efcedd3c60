// treemorph measure_trees --trees_path trees.json
//     (--points_path cloud.ply [--model_path MODEL] | --model_path MODEL)
//
// Per-tree morphology of a merged row (Sec. "Measuring Tree Morphology"):
// segmentation, canopy volume (alpha shape, convex hull, cylinder model),
// the volume-vs-alpha-radius curve, canopy widths and tree height. Writes
// DIR/measurements.csv, DIR/measurements.json, DIR/trees/<id>_alpha.ply,
// DIR/trees/<id>_hull.ply and DIR/merged_cloud.ply (morphology/export.h).
// trees.json: morphology/tree_inputs.h. A COLMAP model's points3D is read as
// the cloud, and its images (pinhole part of each camera) give the
// visibility for the observed canopy share and the top check. A tree that
// fails (no ground, too few points, ...) gets a status reason; the others are
// still measured.

#include <filesystem>
#include <iomanip>
#include <iostream>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "colmap_ext/camera_models.h"
#include "colmap_ext/error.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/pixel_convention.h"
#include "morphology/export.h"
#include "morphology/measure_trees.h"
#include "morphology/ply_io.h"
#include "morphology/tree_inputs.h"

namespace treemorph::cli {
namespace {

std::vector<ViewCamera> CamerasOfModel(const Reconstruction& rec,
                                       const std::string& path) {
  std::vector<ViewCamera> cameras;
  for (const ModelImage& image : rec.images) {
    const ModelCamera* camera = rec.FindCamera(image.camera_id);
    RequireInput(camera != nullptr, path,
                 "image '" + image.name + "' has an unknown camera");
    const CameraModelInfo* info = FindCameraModel(camera->model_id);
    RequireInput(info != nullptr && static_cast<int>(camera->params.size()) ==
                                        info->num_params,
                 path, "camera of image '" + image.name + "' is malformed");
    ViewCamera v;
    v.cam_from_world = image.cam_from_world;
    v.fx = camera->params[info->focal_x_idx];
    v.fy = camera->params[info->focal_y_idx];
    v.cx = OpenCvFromColmapCoordinate(camera->params[info->cx_idx]);
    v.cy = OpenCvFromColmapCoordinate(camera->params[info->cy_idx]);
    v.width = static_cast<int>(camera->width);
    v.height = static_cast<int>(camera->height);
    cameras.push_back(v);
  }
  return cameras;
}

std::string Value(const std::optional<double>& v, int precision) {
  if (!v) return "-";
  std::ostringstream s;
  s << std::fixed << std::setprecision(precision) << *v;
  return s.str();
}

int RunMeasureTrees(int argc, char** argv) {
  return RunGuarded("measure_trees", [&] {
    std::string trees_path, points_path, model_path, output_path;
    MeasureOptions m;
    std::string side_registration = "ground";
    bool use_cameras = true;
    Options options("measure_trees",
                    "Segments a merged row into trees and measures canopy "
                    "volume (alpha shape, convex hull, cylinder), canopy "
                    "widths and tree height; writes measurements.csv/json "
                    "and PLY meshes.");
    options.AddRequired("trees_path", &trees_path,
                        "per-tree trunks and local grounds (JSON, "
                        "morphology/tree_inputs.h)");
    options.Add("points_path", &points_path, "merged point cloud (PLY)");
    options.Add("model_path", &model_path,
                "a COLMAP model folder: its cameras (visibility) and, without "
                "--points_path, its points3D as the cloud");
    options.AddRequired("output_path", &output_path, "output folder");
    options.Add("alpha_radius_m", &m.alpha.fixed_radius_m,
                "alpha RADIUS in metres (CGAL alpha = radius^2; paper: 0.8); "
                "0 = automatic (smallest hole-free radius)");
    options.Add("min_alpha_radius_m", &m.alpha.curve.min_radius_m,
                "smallest radius of the volume curve / automatic search");
    options.Add("max_alpha_radius_m", &m.alpha.curve.max_radius_m,
                "largest radius of the volume curve / automatic search");
    options.Add("alpha_steps", &m.alpha.curve.num_steps,
                "number of radii of the curve (log spaced)");
    options.Add("max_void_fraction", &m.alpha.max_void_fraction,
                "automatic alpha: largest share of enclosed voids");
    options.Add("surface_smoothing_radius_m", &m.surface_smoothing_radius_m,
                "canopy points replaced by their neighbourhood mean within "
                "this radius before widths, volumes and height (0 = off, "
                "the default: it also pulls in the crown's outermost "
                "leaves)");
    options.Add("voxel_subsample_m", &m.voxel_subsample_m,
                "one canopy point per voxel before the alpha shape (0 = all)");
    options.Add("ground_band_m", &m.segmentation.ground_band_m,
                "points below this height over the local ground are ground");
    options.Add("cuboid_half_width_m", &m.segmentation.cuboid_half_width_m,
                "cuboid half-width across the row (0 = the distance from the "
                "trunk to the cutting plane, the paper's square)");
    options.Add("cut_at_density_valley", &m.segmentation.cut_at_density_valley,
                "cutting planes at the point-density valley between "
                "neighbouring trunks (0 = midway)");
    options.Add("cut_band_m", &m.segmentation.cut_band_m,
                "the density-valley cut searched per height band of this "
                "size, for crowns that interleave in height (0 = one "
                "vertical plane per pair of trees)");
    options.Add("end_half_length_m", &m.segmentation.end_half_length_m,
                "end trees: half-length beyond the trunk (0 = mirrored)");
    options.Add("detect_pole", &m.segmentation.detect_pole,
                "detect the trellis pole near each trunk when not given");
    options.Add("remove_wires", &m.segmentation.remove_wires,
                "remove trellis-wire points (linear along the row) before "
                "the per-tree assignment");
    options.Add("wire_radius_m", &m.segmentation.wire_radius_m,
                "neighbourhood radius of the wire test");
    options.Add("wire_bridge_max_gap_m",
                &m.segmentation.wire_bridge_max_gap_m,
                "wires tracked along the row are bridged through crowns up "
                "to this long (0 = only the wire points themselves)");
    options.Add("canopy_base_by_colour", &m.canopy_base.use_foliage_colour,
                "canopy base at the lowest foliage-coloured (excess green) "
                "slice, not at bare branches (0 = any off-trunk point)");
    options.Add("canopy_foliage_only", &m.canopy_foliage_only,
                "volumes, widths and height of the canopy's foliage-coloured "
                "(excess green) points only, without bare wood (0 = every "
                "point above the canopy base)");
    options.Add("min_foliage_component_points",
                &m.min_foliage_component_points,
                "with canopy_foliage_only: foliage components (voxels of "
                "the segmentation's component size) smaller than this are "
                "specks and left out (<= 1 keeps all)");
    options.Add("side_registration", &side_registration,
                "per tree, move each side's points along the ground normal "
                "(needs a cloud with sides, from fuse_cloud): ground = its "
                "local ground onto the mean ground at the trunk (needs "
                "ground_front/ground_back in trees.json), crown = half the "
                "offset of the crown top both sides see, none");
    options.Add("top_percentile", &m.height.top_percentile,
                "tree height percentile of the alpha-shape points (100 = max)");
    options.Add("use_cameras", &use_cameras,
                "with --model_path: observed share and top check from the "
                "model's images (also when the cloud is --points_path)");
    if (!options.Parse(argc, argv)) return 0;
    m.side_registration = SideRegistrationFromName(side_registration);
    if (points_path.empty() && model_path.empty()) {
      throw std::invalid_argument(
          "give --points_path (the cloud), --model_path (its points3D as the "
          "cloud), or both (the cloud, and the model's cameras)");
    }
    m.Check();

    const std::vector<TreeInput> trees = ReadTreeInputs(trees_path);
    for (const TreeInput& t : trees) {
      for (const std::string& key : t.rejected_grounds) {
        std::cerr << "measure_trees: " << trees_path << ": " << t.seed.id
                  << ": " << key
                  << " left out (its normal is more than 60 degrees from the "
                     "trunk axis: a failed fit)"
                  << std::endl;
      }
    }
    PointCloud cloud;
    std::vector<ViewCamera> cameras;
    if (!points_path.empty()) {
      cloud = ReadPointCloudPly(points_path);
      RequireInput(cloud.size() > 0, points_path, "the point cloud is empty");
      if (!model_path.empty() && use_cameras) {
        cameras = CamerasOfModel(ReadModel(model_path), model_path);
      }
    } else {
      const Reconstruction rec = ReadModel(model_path);
      for (const ModelPoint3D& p : rec.points3D) {
        cloud.positions.push_back(p.xyz);
        cloud.colors.push_back({p.rgb[0], p.rgb[1], p.rgb[2]});
      }
      RequireInput(cloud.size() > 0, model_path, "the model has no 3D points");
      if (use_cameras) cameras = CamerasOfModel(rec, model_path);
    }
    std::cout << "measure_trees: " << cloud.size() << " points, "
              << trees.size() << " trees" << std::endl;
    bool any_ground = false;
    for (const TreeInput& t : trees) any_ground |= t.seed.ground.has_value();
    RequireInput(any_ground, trees_path, "no tree has a local ground plane");

    VisibilityPredicate visible;
    if (!cameras.empty()) visible = FrustumVisibility(cameras, m.visibility);
    const RowMeasurement row =
        MeasureTrees(cloud, trees, m, cameras.empty() ? nullptr : &visible);
    const auto files = WriteMorphologyOutputs(output_path, cloud, row);

    std::cout << "tree_id  height_m  alpha_m3  hull_m3  cylinder_m3  alpha_m  "
                 "status\n";
    int ok = 0;
    for (const TreeMeasurement& t : row.trees) {
      ok += t.status == "ok";
      std::cout << t.tree_id << "  " << Value(t.tree_height_m, 3) << "  "
                << Value(t.canopy_volume_alpha_m3, 3) << "  "
                << Value(t.canopy_volume_convex_hull_m3, 3) << "  "
                << Value(t.canopy_volume_cylinder_m3, 3) << "  "
                << Value(t.alpha_m, 3) << "  " << t.status << "\n";
    }
    std::cout << ok << " of " << row.trees.size() << " trees measured; wrote "
              << files.size() << " files to " << output_path << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("measure_trees",
                           "segment a merged row into trees; canopy volume "
                           "(alpha shape, hull, cylinder), widths, height",
                           RunMeasureTrees);

}  // namespace treemorph::cli
