#include "morphology/build_trees.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>
#include <stdexcept>

#include "colmap_ext/error.h"
#include "colmap_ext/labelme.h"
#include "semantic/depth_refinement.h"
#include "semantic/trunk_fit.h"

namespace treemorph {
namespace {

namespace fs = std::filesystem;

// One side in the merged frame with its poses inverted once, frame lookup
// by stem, and the depth maps cached as they are read (one tree at a time).
struct SideContext {
  const MergedSide* merged = nullptr;
  std::vector<Rigid3d> world_from_cameras;
  std::map<std::string, size_t> index_of_stem;
  std::map<size_t, cv::Mat> depth_cache;

  explicit SideContext(const MergedSide& side) : merged(&side) {
    for (size_t i = 0; i < side.frames.size(); ++i) {
      index_of_stem[side.frames[i]->stem] = i;
      world_from_cameras.push_back(side.cam_from_worlds[i].Inverse());
    }
  }

  const cv::Mat& Depth(size_t i) {
    auto it = depth_cache.find(i);
    if (it != depth_cache.end()) return it->second;
    cv::Mat d = merged->Depth(i);
    if (d.empty()) {
      const CameraIntrinsics& color = merged->row->rig().color;
      d = cv::Mat::zeros(color.height, color.width, CV_32F);
    }
    return depth_cache.emplace(i, d).first->second;
  }
};

// An annotated frame of a side's trunk, with its polygon (empty when the
// row has no trunk polygon of this tree in that frame).
struct AnnotatedFrame {
  size_t index = 0;
  std::vector<Eigen::Vector2d> polygon;
  const ObjectObservation* observation = nullptr;
};

std::vector<AnnotatedFrame> AnnotatedFrames(const SideContext& ctx,
                                            const TrunkObject& trunk,
                                            size_t* num_unregistered) {
  std::map<size_t, AnnotatedFrame> out;
  auto add = [&](const std::string& image_name, const ObjectObservation* obs) {
    const std::string stem = fs::path(image_name).stem().string();
    const auto it = ctx.index_of_stem.find(stem);
    if (it == ctx.index_of_stem.end()) {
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
        ctx.merged->row->ReadAnnotation(*ctx.merged->frames[i]);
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

// One TSDF volume of the frames nearest to the annotated ones, their depth
// cropped to the trunk's neighbourhood (within radius + crop_margin_m of the
// side's axis and crop_margin_m of the height slice: keeps the volume small).
TsdfVolume FuseTrunkNeighbourhood(SideContext* ctx, const TrunkObject& trunk,
                                  const std::vector<AnnotatedFrame>& annotated,
                                  const Plane& ground, double height_m,
                                  const CameraRays& rays,
                                  const BuildTreesOptions& o) {
  std::set<size_t> fused;
  for (const AnnotatedFrame& a : annotated) {
    for (size_t i : SelectFusionFrames(ctx->world_from_cameras, a.index,
                                       o.num_fused_frames,
                                       o.angle_weight_m_per_rad)) {
      fused.insert(i);
    }
  }
  TsdfOptions to;
  to.voxel_size_m = o.tsdf_voxel_m;
  to.max_depth_m = o.max_depth_m;
  TsdfVolume volume(to);
  Cylinder crop = trunk.cylinder;
  crop.radius += o.crop_margin_m;
  const double max_height_offset =
      o.trunk.slice_half_height_m + o.crop_margin_m;
  std::vector<cv::Mat> cropped;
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
                max_height_offset) {
          row[u] = 0.0f;
        }
      }
    }
    cropped.push_back(d);
  }
  std::vector<TsdfFrame> frames;
  size_t k = 0;
  for (size_t i : fused) {
    frames.push_back({&cropped[k++], ctx->world_from_cameras[i]});
  }
  volume.IntegrateFrames(frames, rays);
  return volume;
}

// The boundary lines of one annotated frame as an Eq. (8) edge frame.
TrunkEdgeFrame EdgeFrame(const SideContext& ctx, const AnnotatedFrame& a,
                         const Rigid3d& world_from_cam,
                         const TrunkEdgeOptions& edges) {
  const CameraIntrinsics& camera = ctx.merged->row->rig().color;
  const Frame& frame = *ctx.merged->frames[a.index];
  const cv::Mat color = ctx.merged->row->ReadColor(frame);
  const TrunkBoundaryLines lines =
      DetectTrunkBoundaryLines(color, a.polygon, edges);
  Eigen::Vector2d inside = Eigen::Vector2d::Zero();
  for (const auto& p : a.polygon) inside += p;
  inside /= static_cast<double>(a.polygon.size());
  TrunkEdgeFrame f;
  f.image_name = frame.stem;
  f.cam_from_world = world_from_cam.Inverse();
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
  return f;
}

// The trunk points and edge frames of one side of one tree.
TwoSidedTrunkSideInput SideInput(SideContext* ctx, const TrunkObject& trunk,
                                 const Plane& ground, double height_m,
                                 const CameraRays& rays,
                                 const BuildTreesOptions& o,
                                 size_t* num_unregistered) {
  TwoSidedTrunkSideInput in;
  in.initial = trunk.cylinder;
  const std::vector<AnnotatedFrame> annotated =
      AnnotatedFrames(*ctx, trunk, num_unregistered);
  const CameraIntrinsics& camera = ctx->merged->row->rig().color;
  const cv::Size size(camera.width, camera.height);

  std::optional<TsdfVolume> volume;
  if (o.trunk_points == "tsdf" && !annotated.empty()) {
    volume.emplace(FuseTrunkNeighbourhood(ctx, trunk, annotated, ground,
                                          height_m, rays, o));
  }
  for (const AnnotatedFrame& a : annotated) {
    const Rigid3d& wfc = ctx->world_from_cameras[a.index];
    const bool has_polygon = a.polygon.size() >= 3;
    if (has_polygon && o.trunk_points != "observations") {
      const cv::Mat mask = TrunkPolygonMask(a.polygon, size);
      if (o.trunk_points == "tsdf") {
        const double z0 = (wfc.Inverse() * trunk.cylinder.point).z();
        AddFusedSurfacePoints(*volume, mask, rays, wfc, z0,
                              trunk.cylinder.radius + o.crop_margin_m,
                              &in.points);
      } else {
        AddMaskedPoints(ctx->Depth(a.index), mask, rays, wfc, o.max_depth_m,
                        &in.points);
      }
    } else if (a.observation) {
      for (const Eigen::Vector3d& x : a.observation->points_in_camera) {
        in.points.push_back(wfc * x);
      }
    }
    if (o.trunk.use_edges && has_polygon) {
      TrunkEdgeFrame f = EdgeFrame(*ctx, a, wfc, o.edges);
      if (!f.line_normals.empty()) in.frames.push_back(std::move(f));
    }
  }
  ctx->depth_cache.clear();  // keep the cache to one tree's frames
  return in;
}

// One tree: the fallback trunk of the sides' cylinders, the ground, and
// Eq. (8) when there is a ground.
BuiltTree BuildTree(const std::string& id, const SideSemantics& front,
                    const SideSemantics& back, SideContext* ctx_f,
                    SideContext* ctx_b, const CameraRays& rays,
                    const BuildTreesOptions& o, BuildTreesResult* result) {
  const TrunkObject* tf = front.FindTrunk(id);
  const TrunkObject* tb = back.FindTrunk(id);
  const GroundObject* gf = front.FindGround(id);
  const GroundObject* gb = back.FindGround(id);
  const std::optional<Plane> ground = MeanLocalGround(gf, gb);
  BuiltTree out;
  TreeInput& tree = out.input;
  tree.seed.id = id;
  const TrunkObject* any = tf ? tf : tb;
  tree.seed.trunk_point = any->cylinder.point;
  tree.seed.trunk_axis = any->cylinder.axis.normalized();
  if (ground && tree.seed.trunk_axis.dot(ground->normal) < 0.0)
    tree.seed.trunk_axis = -tree.seed.trunk_axis;
  tree.seed.ground = ground;
  if (gf && gb) {
    tree.ground_front = gf->plane;
    tree.ground_back = gb->plane;
  }
  out.ground_source = !ground ? "none" : gf && gb ? "mean of both sides"
                                                  : "one side";
  if (!ground) {
    out.status = "no_ground";
    ++result->num_none;
    return out;
  }
  TwoSidedTrunkInput in;
  in.ground = *ground;
  in.measurement_height_m =
      tf && tf->measurement_height_m   ? *tf->measurement_height_m
      : tb && tb->measurement_height_m ? *tb->measurement_height_m
                                       : o.measurement_height_m;
  if (tf) {
    in.front = SideInput(ctx_f, *tf, *ground, in.measurement_height_m, rays,
                         o, &result->num_unregistered);
  }
  if (tb) {
    in.back = SideInput(ctx_b, *tb, *ground, in.measurement_height_m, rays, o,
                        &result->num_unregistered);
  }
  const TwoSidedTrunkResult& r = out.fit = FitTwoSidedTrunk(in, o.trunk);
  out.status = r.status;
  if (r.diameter_m) {
    tree.seed.trunk_point = r.trunk.point;
    tree.seed.trunk_axis = r.trunk.axis;
    tree.seed.trunk_radius_m = r.radius_m;
    tree.trunk_diameter_m = r.diameter_m;
    tree.trunk_diameter_front_m = r.front.diameter_m;
    tree.trunk_diameter_back_m = r.back.diameter_m;
  }
  if (r.status == "one_side_only") {
    ++result->num_one;
    out.status += std::string(" (") +
                  (r.front.diameter_m ? "back: " + r.back.status
                                      : "front: " + r.front.status) +
                  ")";
  } else if (r.status == "no_side") {
    ++result->num_none;
    out.status +=
        " (front: " + r.front.status + ", back: " + r.back.status + ")";
  } else {
    ++result->num_both;
  }
  return out;
}

}  // namespace

void BuildTreesOptions::Check() const {
  constexpr const char* kName = "BuildTreesOptions";
  RequireOption(trunk_points == "tsdf" || trunk_points == "depth" ||
                    trunk_points == "observations",
                kName, "trunk_points",
                "must be tsdf, depth or observations, not \"" + trunk_points +
                    "\"");
  RequireOption(num_fused_frames >= 1, kName, "num_fused_frames",
                "must be >= 1");
  RequireOption(angle_weight_m_per_rad >= 0.0, kName, "angle_weight_m_per_rad",
                "must be >= 0");
  RequireOption(tsdf_voxel_m > 0.0, kName, "tsdf_voxel_m", "must be > 0");
  RequireOption(crop_margin_m > 0.0, kName, "crop_margin_m", "must be > 0");
  RequireOption(max_depth_m > 0.0, kName, "max_depth_m", "must be > 0");
  RequireOption(measurement_height_m >= 0.0, kName, "measurement_height_m",
                "must be >= 0");
  trunk.Check();
  edges.Check();
}

std::optional<Plane> MeanLocalGround(const GroundObject* f,
                                     const GroundObject* b) {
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

BuildTreesResult BuildTrees(const MergedSide& front_side,
                            const MergedSide& back_side,
                            const SideSemantics& front,
                            const SideSemantics& back,
                            const BuildTreesOptions& options) {
  options.Check();
  if (!front_side.row || front_side.row != back_side.row) {
    throw std::invalid_argument(
        "BuildTrees: both sides must come from the same row dataset");
  }
  SideContext ctx_f(front_side), ctx_b(back_side);
  const CameraRays rays(front_side.row->rig().color);
  // Tree ids: the front's in file order, then those only the back has.
  std::vector<std::string> ids;
  for (const TrunkObject& tr : front.trunks) ids.push_back(tr.tree_id);
  for (const TrunkObject& tr : back.trunks) {
    if (!front.FindTrunk(tr.tree_id)) ids.push_back(tr.tree_id);
  }
  BuildTreesResult result;
  for (const std::string& id : ids) {
    result.trees.push_back(
        BuildTree(id, front, back, &ctx_f, &ctx_b, rays, options, &result));
  }
  return result;
}

}  // namespace treemorph
