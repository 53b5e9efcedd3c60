// treemorph build_trees --row_path ROW --workspace WS [--output WS/trees.json]
//     [--depth_subdir depth_refined] [--measurement_height_m 0.3]
//     [--slice_half_height_m 0.05] [--trunk_points tsdf|depth|observations]
//
// The per-tree input of `treemorph measure_trees` (trees.json,
// morphology/tree_inputs.h) after the semantic BA, with the trunk diameter
// of Eq. (8) (morphology/two_sided_trunk.h) from both sides jointly and
// from each side alone. Reads
//   WS/merged/                    one COLMAP model of both sides (image
//                                 names "front/NNNNNN.png", "back/...")
//   WS/merged/front_semantics.json, back_semantics.json
//                                 each side's trunks and grounds in the
//                                 merged frame (semantic/semantic_objects.h)
//   ROW/SIDE/annotations/         the annotated frames' trunk polygons
//   ROW/SIDE/color, depth (or WS/SIDE/<depth_subdir> when it exists)
// Per tree and side:
//   * annotated frames: the side's trunk frame fits and observations;
//   * trunk points X_p (--trunk_points):
//       tsdf (default): ONE TSDF volume (tsdf_voxel_m) per tree and side
//         fusing the num_fused_frames frames nearest (by pose) to each
//         annotated frame, their depth cropped to within crop_margin_m of
//         the side's trunk cylinder and of the height slice; for every
//         pixel inside each annotated frame's trunk polygon, the first
//         zero crossing of the TSDF along its ray near the trunk;
//       depth: the (refined) depth pixels inside each annotated polygon;
//       observations: the annotated depth points of the semantics file;
//     all carried into the merged frame with the frames' merged poses;
//   * boundary lines of every annotated frame (Canny + TLS inside the
//     polygon's silhouette band, semantic/trunk_edges.h) as interpretation
//     plane normals.
// Local ground: the MEAN of the two sides' local ground planes when both
// sides have one (normals averaged, points averaged), else the one side's.
// Measurement height: the semantics' value (front, else back), else
// --measurement_height_m. trees.json gets trunk point (on the joint axis at
// the measurement height) / axis / radius_m = r_d / diameter_m = 2 r_d /
// diameter_front_m / diameter_back_m (one side alone) and the ground, plus
// each side's own ground (ground_front, ground_back) when both have one:
// measure_trees registers the two sides at the ground with them.
// A tree that cannot be measured still gets its trunk and ground (no
// diameter), with its status printed.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "cli/merged_side.h"
#include "cli/options.h"
#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"
#include "colmap_ext/model_io.h"
#include "colmap_ext/row_dataset.h"
#include "morphology/tree_inputs.h"
#include "morphology/two_sided_trunk.h"
#include "semantic/depth_refinement.h"
#include "semantic/semantic_objects.h"
#include "semantic/trunk_edges.h"
#include "semantic/trunk_fit.h"
#include "semantic/tsdf.h"

namespace treemorph::cli {
namespace {

namespace fs = std::filesystem;

SideSemantics ReadSide(const std::string& path, const std::string& expected) {
  SideSemantics s = ReadSideSemantics(path);
  if (s.side != expected) {
    throw InputError(
        path, "holds side \"" + s.side + "\", expected \"" + expected + "\"");
  }
  return s;
}

// One side of the row in the merged frame (cli/merged_side.h) with its
// merged camera poses inverted once, frame lookup by stem, and the depth
// maps cached as they are read.
struct SideContext {
  MergedSide merged;
  std::vector<Rigid3d> world_from_cameras;
  std::map<std::string, size_t> index_of_stem;
  std::map<size_t, cv::Mat> depth_cache;

  const cv::Mat& Depth(size_t i) {
    auto it = depth_cache.find(i);
    if (it != depth_cache.end()) return it->second;
    cv::Mat d = merged.Depth(i);
    if (d.empty()) {
      const CameraIntrinsics& color = merged.row->rig().color;
      d = cv::Mat::zeros(color.height, color.width, CV_32F);
    }
    return depth_cache.emplace(i, d).first->second;
  }
};

SideContext MakeSideContext(const RowDataset& row, Side side,
                            const Reconstruction& merged,
                            const std::string& model_path,
                            const std::string& workspace,
                            const std::string& depth_subdir) {
  SideContext ctx;
  ctx.merged =
      LoadMergedSide(row, side, merged, model_path, workspace, depth_subdir);
  for (size_t i = 0; i < ctx.merged.frames.size(); ++i) {
    ctx.index_of_stem[ctx.merged.frames[i]->stem] = i;
    ctx.world_from_cameras.push_back(ctx.merged.cam_from_worlds[i].Inverse());
  }
  return ctx;
}

struct BuildOptions {
  std::string trunk_points = "tsdf";
  int num_fused_frames = 10;
  double angle_weight_m_per_rad = 0.5;
  double tsdf_voxel_m = 0.004;
  double crop_margin_m = 0.12;
  double max_depth_m = 3.0;
  bool use_edges = true;
  TrunkEdgeOptions edges;
};

// The annotated frames of a side's trunk, by stem, with their polygon
// (empty when the row has no trunk polygon of this tree in that frame).
struct AnnotatedFrame {
  size_t index = 0;
  std::vector<Eigen::Vector2d> polygon;
  const ObjectObservation* observation = nullptr;
};

std::vector<AnnotatedFrame> AnnotatedFrames(SideContext* ctx,
                                            const TrunkObject& trunk,
                                            size_t* num_unregistered) {
  std::map<size_t, AnnotatedFrame> out;
  auto add = [&](const std::string& image_name, const ObjectObservation* obs) {
    const std::string stem = fs::path(image_name).stem().string();
    const auto it = ctx->index_of_stem.find(stem);
    if (it == ctx->index_of_stem.end()) {
      ++*num_unregistered;
      return;
    }
    AnnotatedFrame& a = out[it->second];
    a.index = it->second;
    if (obs) a.observation = obs;
  };
  for (const TrunkFrameFit& f : trunk.frame_fits) add(f.image_name, nullptr);
  for (const ObjectObservation& o : trunk.observations) add(o.image_name, &o);
  std::vector<AnnotatedFrame> frames;
  for (auto& [i, a] : out) {
    const std::optional<LabelMeFile> ann =
        ctx->merged.row->ReadAnnotation(*ctx->merged.frames[i]);
    if (ann) {
      const LabelMeShape* best = nullptr;
      for (const LabelMeShape* s : ann->ShapesOfKind(AnnotationKind::kTrunk)) {
        if (s->tree_id != trunk.tree_id) continue;
        if (!best || (best->is_proposal && !s->is_proposal)) best = s;
      }
      if (best) a.polygon = best->points;
    }
    frames.push_back(a);
  }
  return frames;
}

// Pixels of `depth` inside `mask` back-projected and carried to the world.
void AddMaskedPoints(const cv::Mat& depth, const cv::Mat& mask,
                     const CameraRays& rays, const Rigid3d& world_from_cam,
                     double max_depth_m, std::vector<Eigen::Vector3d>* out) {
  for (int v = 0; v < depth.rows; ++v) {
    for (int u = 0; u < depth.cols; ++u) {
      if (!mask.at<uint8_t>(v, u)) continue;
      const double z = depth.at<float>(v, u);
      if (!(z > 0.0) || z > max_depth_m) continue;
      const Eigen::Vector2f& r = rays.ray(u, v);
      out->push_back(world_from_cam * Eigen::Vector3d(z * r.x(), z * r.y(), z));
    }
  }
}

// The fused surface inside `mask`: along each masked pixel's ray, the first
// +/- zero crossing of the TSDF within +-half_range_m of the depth z0 (the
// trunk's), found by marching at half a voxel and interpolating linearly;
// carried to the world. (RayCast of the whole image would march every ray
// over the full depth range.)
void AddFusedSurfacePoints(const TsdfVolume& volume, const cv::Mat& mask,
                           const CameraRays& rays,
                           const Rigid3d& world_from_cam, double z0,
                           double half_range_m,
                           std::vector<Eigen::Vector3d>* out) {
  const double step = 0.5 * volume.options().voxel_size_m;
  const double z_begin =
      std::max(volume.options().min_depth_m, z0 - half_range_m);
  const double z_end = z0 + half_range_m;
  for (int v = 0; v < mask.rows; ++v) {
    for (int u = 0; u < mask.cols; ++u) {
      if (!mask.at<uint8_t>(v, u)) continue;
      const Eigen::Vector2f& r = rays.ray(u, v);
      const Eigen::Vector3d dir(r.x(), r.y(), 1.0);
      float prev = 0.0f;
      bool have_prev = false;
      for (double z = z_begin; z <= z_end; z += step) {
        float f;
        if (!volume.Interpolate(world_from_cam * (z * dir), &f)) {
          have_prev = false;
          continue;
        }
        if (have_prev && prev > 0.0f && f <= 0.0f) {
          const double zc = z - step * f / (f - prev);
          out->push_back(world_from_cam * (zc * dir));
          break;
        }
        prev = f;
        have_prev = true;
      }
    }
  }
}

// The trunk points and edge frames of one side of one tree.
// The TSDF crop: within radius + crop_margin_m of the side's trunk axis and
// within crop_margin_m of the height slice.
TwoSidedTrunkSideInput SideInput(SideContext* ctx, const TrunkObject& trunk,
                                 const Plane& ground, double height_m,
                                 double slice_half_height_m,
                                 const CameraRays& rays, const BuildOptions& bo,
                                 size_t* num_unregistered) {
  TwoSidedTrunkSideInput in;
  in.initial = trunk.cylinder;
  const std::vector<AnnotatedFrame> annotated =
      AnnotatedFrames(ctx, trunk, num_unregistered);
  const CameraIntrinsics& camera = ctx->merged.row->rig().color;
  const cv::Size size(camera.width, camera.height);

  std::optional<TsdfVolume> volume;
  if (bo.trunk_points == "tsdf" && !annotated.empty()) {
    std::set<size_t> fused;
    for (const AnnotatedFrame& a : annotated) {
      for (size_t i :
           SelectFusionFrames(ctx->world_from_cameras, a.index,
                              bo.num_fused_frames, bo.angle_weight_m_per_rad)) {
        fused.insert(i);
      }
    }
    TsdfOptions to;
    to.voxel_size_m = bo.tsdf_voxel_m;
    to.max_depth_m = bo.max_depth_m;
    volume.emplace(to);
    // Depth cropped to the trunk's neighbourhood (keeps the volume small).
    Cylinder crop = trunk.cylinder;
    crop.radius += bo.crop_margin_m;
    std::vector<cv::Mat> cropped;
    std::vector<TsdfFrame> frames;
    for (size_t i : fused) {
      cv::Mat d = ctx->Depth(i).clone();
      const Rigid3d& wfc = ctx->world_from_cameras[i];
      for (int v = 0; v < d.rows; ++v) {
        float* row = d.ptr<float>(v);
        for (int u = 0; u < d.cols; ++u) {
          if (!(row[u] > 0.0f)) continue;
          const Eigen::Vector2f& r = rays.ray(u, v);
          const Eigen::Vector3d x =
              wfc * Eigen::Vector3d(row[u] * r.x(), row[u] * r.y(), row[u]);
          if (crop.SignedDistance(x) > 0.0 ||
              std::abs(HeightAlongAxis(crop, ground, x) - height_m) >
                  slice_half_height_m + bo.crop_margin_m) {
            row[u] = 0.0f;
          }
        }
      }
      cropped.push_back(d);
    }
    size_t k = 0;
    for (size_t i : fused) {
      frames.push_back({&cropped[k++], ctx->world_from_cameras[i]});
    }
    volume->IntegrateFrames(frames, rays);
  }

  for (const AnnotatedFrame& a : annotated) {
    const Rigid3d& wfc = ctx->world_from_cameras[a.index];
    const bool has_polygon = a.polygon.size() >= 3;
    if (has_polygon && bo.trunk_points != "observations") {
      const cv::Mat mask = TrunkPolygonMask(a.polygon, size);
      if (bo.trunk_points == "tsdf") {
        const double z0 = (wfc.Inverse() * trunk.cylinder.point).z();
        AddFusedSurfacePoints(*volume, mask, rays, wfc, z0,
                              trunk.cylinder.radius + bo.crop_margin_m,
                              &in.points);
      } else {
        AddMaskedPoints(ctx->Depth(a.index), mask, rays, wfc, bo.max_depth_m,
                        &in.points);
      }
    } else if (a.observation) {
      for (const Eigen::Vector3d& x : a.observation->points_in_camera) {
        in.points.push_back(wfc * x);
      }
    }
    if (bo.use_edges && has_polygon) {
      const cv::Mat color = ctx->merged.row->ReadColor(*ctx->merged.frames[a.index]);
      const TrunkBoundaryLines lines =
          DetectTrunkBoundaryLines(color, a.polygon, bo.edges);
      Eigen::Vector2d inside = Eigen::Vector2d::Zero();
      for (const auto& p : a.polygon) inside += p;
      inside /= static_cast<double>(a.polygon.size());
      TrunkEdgeFrame f;
      f.image_name = ctx->merged.frames[a.index]->stem;
      f.cam_from_world = wfc.Inverse();
      f.focal_px = 0.5 * (camera.FocalX() + camera.FocalY());
      for (const TrunkBoundaryLine* l : {&lines.left, &lines.right}) {
        if (!l->found) continue;
        f.line_normals.push_back(
            InterpretationPlaneNormal(camera, l->top, l->bottom, inside));
        const Eigen::Vector2d e0 = camera.CameraFromImage(l->top);
        const Eigen::Vector2d e1 = camera.CameraFromImage(l->bottom);
        f.line_ends.push_back({Eigen::Vector3d(e0.x(), e0.y(), 1.0),
                               Eigen::Vector3d(e1.x(), e1.y(), 1.0)});
      }
      if (!f.line_normals.empty()) in.frames.push_back(f);
    }
  }
  // Keep the depth cache to one tree's frames.
  ctx->depth_cache.clear();
  return in;
}

std::optional<Plane> TreeGround(const GroundObject* f, const GroundObject* b) {
  if (f && b) {
    Eigen::Vector3d nb = b->plane.normal;
    if (nb.dot(f->plane.normal) < 0.0) nb = -nb;
    Plane p;
    p.normal = (f->plane.normal + nb).normalized();
    p.point = 0.5 * (f->plane.point + b->plane.point);
    return p;
  }
  if (f) return f->plane;
  if (b) return b->plane;
  return std::nullopt;
}

std::string Mm(const std::optional<double>& v) {
  if (!v) return "-";
  std::ostringstream s;
  s << std::fixed << std::setprecision(1) << *v * 1000.0;
  return s.str();
}

int RunBuildTrees(int argc, char** argv) {
  return RunGuarded("build_trees", [&] {
    std::string row_path, workspace, output, depth_subdir = "depth_refined";
    std::string front_annotations_path, back_annotations_path;
    double measurement_height_m = 0.3;
    bool allow_missing_depth = false;
    TwoSidedTrunkOptions t;
    BuildOptions bo;
    Options options("build_trees",
                    "Per-tree trunks (Eq. (8): one radius shared by both "
                    "sides' cylinders, plus each side alone) and local "
                    "grounds in the merged frame -> trees.json for "
                    "measure_trees.");
    options.AddRequired("row_path", &row_path, "row dataset (rig.json, sides)");
    options.AddRequired("workspace", &workspace,
                        "workspace holding merged/ (treemorph semantic_ba)");
    options.Add("output", &output, "trees.json (default WORKSPACE/trees.json)");
    options.Add("front_annotations_path", &front_annotations_path,
                "LabelMe folder of the front (default ROW/front/annotations)");
    options.Add("back_annotations_path", &back_annotations_path,
                "LabelMe folder of the back (default ROW/back/annotations)");
    options.Add("depth_subdir", &depth_subdir,
                "refined depth folder under WORKSPACE/SIDE/ (raw when absent)");
    options.Add("measurement_height_m", &measurement_height_m,
                "height above the local ground along the axis, when the "
                "semantics give none");
    options.Add("slice_half_height_m", &t.slice_half_height_m,
                "trunk points within +- this of the measurement height");
    options.Add("trunk_points", &bo.trunk_points,
                "tsdf (fused nearby frames), depth (annotated frames), or "
                "observations (the semantics' annotated points)");
    options.Add("num_fused_frames", &bo.num_fused_frames,
                "tsdf: frames fused per annotated frame (itself included)");
    options.Add("tsdf_voxel_m", &bo.tsdf_voxel_m, "tsdf: voxel edge (m)");
    options.Add("crop_margin_m", &bo.crop_margin_m,
                "tsdf: depth kept within radius + this of the side's trunk");
    options.Add("max_depth_m", &bo.max_depth_m, "farther depth is ignored");
    options.Add("use_edges", &t.use_edges,
                "the boundary-line terms of the annotated frames");
    options.Add("point_sigma_m", &t.point_sigma_m, "trunk point noise (m)");
    options.Add("max_arc_deg", &t.max_arc_deg,
                "point term: each side's central arc within this angle of "
                "its view direction (90 = all)");
    options.Add("edge_residual", &t.edge_residual,
                "E_l form: ends (segment ends to the boundary plane) or "
                "normal (unit line difference, Eq. (8) literally)");
    options.Add("edge_gate_m", &t.edge_gate_m,
                "lines farther than this (m at the trunk) from the depth-only "
                "cylinder's boundaries are dropped");
    options.Add("edge_sigma_px", &t.edge_sigma_px, "boundary line noise (px)");
    options.Add("depth_effective_samples", &t.depth_effective_samples,
                "effective independent depth measurements per side");
    options.Add("allow_missing_depth", &allow_missing_depth,
                "accept frames without depth");
    if (!options.Parse(argc, argv)) return 0;
    bo.use_edges = t.use_edges;
    t.Check();
    bo.edges.Check();
    if (bo.trunk_points != "tsdf" && bo.trunk_points != "depth" &&
        bo.trunk_points != "observations") {
      throw std::invalid_argument(
          "--trunk_points must be tsdf, depth or observations");
    }
    if (bo.num_fused_frames < 1)
      throw std::invalid_argument("--num_fused_frames must be >= 1");
    if (!(bo.tsdf_voxel_m > 0.0))
      throw std::invalid_argument("--tsdf_voxel_m must be > 0");
    if (!(bo.crop_margin_m > 0.0))
      throw std::invalid_argument("--crop_margin_m must be > 0");
    if (!(measurement_height_m >= 0.0))
      throw std::invalid_argument("--measurement_height_m must be >= 0");
    if (output.empty()) output = workspace + "/trees.json";
    const auto t0 = std::chrono::steady_clock::now();

    RowLoadOptions load;
    load.allow_missing_depth = allow_missing_depth;
    load.front_annotation_dir = front_annotations_path;
    load.back_annotation_dir = back_annotations_path;
    const RowDataset row = RowDataset::Load(row_path, load);
    const std::string model_path = workspace + "/merged";
    const Reconstruction merged = ReadModel(model_path);
    const SideSemantics front =
        ReadSide(model_path + "/front_semantics.json", "front");
    const SideSemantics back =
        ReadSide(model_path + "/back_semantics.json", "back");
    SideContext ctx_f = MakeSideContext(row, Side::kFront, merged, model_path,
                                        workspace, depth_subdir);
    SideContext ctx_b = MakeSideContext(row, Side::kBack, merged, model_path,
                                        workspace, depth_subdir);
    const CameraRays rays(row.rig().color);
    std::cout << "build_trees: " << ctx_f.merged.frames.size() << " front and "
              << ctx_b.merged.frames.size() << " back registered frames; trunk "
              << "points: " << bo.trunk_points << " ("
              << (ctx_f.merged.use_refined ? "refined" : "raw") << " front depth, "
              << (ctx_b.merged.use_refined ? "refined" : "raw") << " back depth)"
              << std::endl;

    // Tree ids: the front's in file order, then those only the back has.
    std::vector<std::string> ids;
    for (const TrunkObject& tr : front.trunks) ids.push_back(tr.tree_id);
    for (const TrunkObject& tr : back.trunks) {
      if (!front.FindTrunk(tr.tree_id)) ids.push_back(tr.tree_id);
    }
    std::vector<TreeInput> trees;
    size_t num_unregistered = 0;
    int num_both = 0, num_one = 0, num_none = 0;
    std::cout << "tree_id  status  d_both_mm  d_front_mm  d_back_mm  "
                 "axis_offset_mm  points_f/b  lines_f/b  ground"
              << std::endl;
    for (const std::string& id : ids) {
      const TrunkObject* tf = front.FindTrunk(id);
      const TrunkObject* tb = back.FindTrunk(id);
      const std::optional<Plane> ground =
          TreeGround(front.FindGround(id), back.FindGround(id));
      TreeInput tree;
      tree.seed.id = id;
      // Fallback trunk (no diameter): the sides' cylinders.
      const TrunkObject* any = tf ? tf : tb;
      tree.seed.trunk_point = any->cylinder.point;
      tree.seed.trunk_axis = any->cylinder.axis.normalized();
      if (ground && tree.seed.trunk_axis.dot(ground->normal) < 0.0)
        tree.seed.trunk_axis = -tree.seed.trunk_axis;
      tree.seed.ground = ground;
      if (front.FindGround(id) && back.FindGround(id)) {
        tree.ground_front = front.FindGround(id)->plane;
        tree.ground_back = back.FindGround(id)->plane;
      }
      std::string status = "no_ground";
      TwoSidedTrunkResult r;
      if (ground) {
        TwoSidedTrunkInput in;
        in.ground = *ground;
        in.measurement_height_m =
            tf && tf->measurement_height_m   ? *tf->measurement_height_m
            : tb && tb->measurement_height_m ? *tb->measurement_height_m
                                             : measurement_height_m;
        if (tf) {
          in.front =
              SideInput(&ctx_f, *tf, *ground, in.measurement_height_m,
                        t.slice_half_height_m, rays, bo, &num_unregistered);
        }
        if (tb) {
          in.back =
              SideInput(&ctx_b, *tb, *ground, in.measurement_height_m,
                        t.slice_half_height_m, rays, bo, &num_unregistered);
        }
        r = FitTwoSidedTrunk(in, t);
        status = r.status;
        if (r.diameter_m) {
          tree.seed.trunk_point = r.trunk.point;
          tree.seed.trunk_axis = r.trunk.axis;
          tree.seed.trunk_radius_m = r.radius_m;
          tree.trunk_diameter_m = r.diameter_m;
          tree.trunk_diameter_front_m = r.front.diameter_m;
          tree.trunk_diameter_back_m = r.back.diameter_m;
        }
        if (r.status != "one_side_only" && r.status != "no_side") {
          ++num_both;
        } else if (r.status == "one_side_only") {
          ++num_one;
          status += std::string(" (") +
                    (r.front.diameter_m ? "back: " + r.back.status
                                        : "front: " + r.front.status) +
                    ")";
        } else {
          ++num_none;
          status +=
              " (front: " + r.front.status + ", back: " + r.back.status + ")";
        }
      } else {
        ++num_none;
      }
      trees.push_back(tree);
      std::cout << id << "  " << status << "  " << Mm(tree.trunk_diameter_m)
                << "  " << Mm(r.front.diameter_m) << "  "
                << Mm(r.back.diameter_m) << "  " << Mm(r.axis_offset_m) << "  "
                << r.front.num_slice_points << "/" << r.back.num_slice_points
                << "  " << r.front.num_edge_terms << "/"
                << r.back.num_edge_terms << " (-" << r.front.num_edge_rejected
                << "/-" << r.back.num_edge_rejected << ")  "
                << (ground ? (front.FindGround(id) && back.FindGround(id)
                                  ? "mean of both sides"
                                  : "one side")
                           : "none")
                << std::endl;
    }
    if (num_unregistered > 0) {
      std::cout << "build_trees: " << num_unregistered
                << " annotated frames are not in " << model_path << " (skipped)"
                << std::endl;
    }
    WriteStringAtomically(output, TreeInputsToJson(trees));
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
            .count();
    std::cout << "build_trees: " << trees.size() << " trees (" << num_both
              << " both sides, " << num_one << " one side only, " << num_none
              << " without diameter), " << std::fixed << std::setprecision(1)
              << seconds << " s; wrote " << output << std::endl;
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("build_trees",
                           "trees.json for measure_trees: Eq. (8) two-sided "
                           "trunk diameter per tree, local grounds",
                           RunBuildTrees);

}  // namespace treemorph::cli
