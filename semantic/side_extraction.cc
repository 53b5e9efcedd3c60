#include "semantic/side_extraction.h"

#include <ceres/ceres.h>
#include <algorithm>
#include <array>
#include <cmath>
#include <exception>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>

#include "colmap_ext/error.h"
#include "colmap_ext/parallel.h"
#include "colmap_ext/row_dataset.h"
#include "semantic/annotation_propagation.h"
#include "semantic/cylinder.h"
#include "semantic/trunk_cost_functions.h"
#include "semantic/world_boundary_cost_functions.h"

namespace treemorph {

namespace {

constexpr double kRadToDeg = 180.0 / M_PI;
// Scale of the Cauchy loss on the boundary-line residuals of the joint
// refit, in units of edge_sigma_px: line ends further than a few sigma off
// (a boundary line fitted to a background edge, measured on the synthetic
// rows: 4-16 px at one end in a third of the frames) lose their pull.
constexpr double kLineLossScale = 2.0;

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double c = a.normalized().dot(b.normalized());
  return std::acos(std::clamp(c, -1.0, 1.0)) * kRadToDeg;
}

// Unsigned angle between two lines' directions.
double LineAngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double c = std::abs(a.normalized().dot(b.normalized()));
  return std::acos(std::min(1.0, c)) * kRadToDeg;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

template <typename T>
std::vector<T> SubsampleEvenly(const std::vector<T>& v, int max_count) {
  if (max_count <= 0 || static_cast<int>(v.size()) <= max_count) return v;
  std::vector<T> out;
  out.reserve(max_count);
  for (int k = 0; k < max_count; ++k) {
    out.push_back(v[static_cast<size_t>(k) * v.size() / max_count]);
  }
  return out;
}

Cylinder ToWorld(const Rigid3d& world_from_camera, const Cylinder& c) {
  Cylinder w;
  w.point = world_from_camera * c.point;
  w.axis = (world_from_camera.RotationMatrix() * c.axis).normalized();
  w.radius = c.radius;
  return w;
}

// Polygon of a ground shape; empty = the whole frame.
std::vector<Eigen::Vector2d> GroundShapePolygon(const LabelMeShape& s) {
  if (s.shape_type == "rectangle" && s.points.size() == 2) {
    const Eigen::Vector2d a = s.points[0], b = s.points[1];
    const Eigen::Vector2d lo = a.cwiseMin(b), hi = a.cwiseMax(b);
    return {lo, Eigen::Vector2d(hi.x(), lo.y()), hi,
            Eigen::Vector2d(lo.x(), hi.y())};
  }
  if (s.shape_type == "polygon" && s.points.size() >= 3) return s.points;
  return {};
}

// Step 1b: inside the polygon, depth pixels more than max_radius_m + 3
// sigma behind the trunk's front (the 10th percentile of the polygon's
// depths: the trunk is the nearest surface of an annotated band, and
// covers well over 10% of it) are background seen through the annotation
// slack or mixed pixels; they are set to 0 in `depth` (a copy).
void ApplyForegroundGate(const std::vector<Eigen::Vector2d>& polygon,
                         const SideExtractionOptions& o, cv::Mat* depth) {
  if (depth->empty() || depth->type() != CV_32F || polygon.size() < 3) return;
  const cv::Mat mask = PolygonMask(
      ClipPolygonToImage(polygon, depth->cols, depth->rows), depth->size());
  std::vector<float> zs;
  for (int v = 0; v < depth->rows; ++v) {
    for (int u = 0; u < depth->cols; ++u) {
      const float z = depth->at<float>(v, u);
      if (mask.at<uint8_t>(v, u) && z >= o.trunk.min_depth_m &&
          z <= o.trunk.max_depth_m) {
        zs.push_back(z);
      }
    }
  }
  if (zs.size() < 10) return;
  const size_t q = zs.size() / 10;
  std::nth_element(zs.begin(), zs.begin() + q, zs.end());
  const double front = zs[q];
  const double limit = front + o.trunk.ransac.max_radius_m +
                       o.trunk.inlier_sigmas * TrunkDepthSigma(o.trunk, front);
  for (int v = 0; v < depth->rows; ++v) {
    for (int u = 0; u < depth->cols; ++u) {
      float& z = depth->at<float>(v, u);
      if (mask.at<uint8_t>(v, u) && z > limit) z = 0.0f;
    }
  }
}

// One frame's share of the joint refit: its trunk points (world) and its
// observed boundary lines (interpretation-plane normals, camera frame).
struct JointFrame {
  Rigid3d cam_from_world;
  // All trunk inliers of the frame fit (depth-only pass) and those away from
  // the boundary lines (pass with the lines, as the single-frame fit).
  std::vector<Eigen::Vector3d> points_world, refine_points_world;
  double point_weight = 1.0;  // (1 / sigma_d) sqrt(n_eff / N)
  double refine_point_weight = 1.0;
  bool has_lines = false;
  Eigen::Vector3d n_a = Eigen::Vector3d::Zero(), n_b = Eigen::Vector3d::Zero();
  // Unit rays (camera frame) through the ends of the two boundary segments.
  Eigen::Vector3d a_top, a_bottom, b_top, b_bottom;
  double sqrt_lambda = 0;  // f / edge_sigma_px
};

// Eq. (4) over several frames at once, in world coordinates: the point
// terms of every frame (Huber at 2 sigma_d as in the single-frame fit) and,
// with use_lines, the boundary-line terms of every frame (Cauchy loss at
// kLineLossScale) with the AXIS HELD: the lines then refine the radius and
// the axis position, the axis comes from the depth-only pass before.
// Two rounds; the second keeps the points within gate_m of the first
// round's surface. Returns false (and leaves *cyl) when Ceres finds no
// usable solution.
bool JointRefit(const std::vector<JointFrame>& frames, bool use_lines,
                double sigma_d, double gate_m, double min_radius,
                double max_radius, Cylinder* cyl) {
  Cylinder cur = *cyl;
  for (int round = 0; round < 2; ++round) {
    Eigen::Vector3d e1, e2;
    OrthonormalBasis(cur.axis, &e1, &e2);
    double axis[3] = {cur.axis.x(), cur.axis.y(), cur.axis.z()};
    double offset[2] = {0, 0};
    double radius = std::clamp(cur.radius, min_radius, max_radius);
    ceres::Problem problem;
    int n = 0;
    for (const JointFrame& f : frames) {
      const auto& pts = use_lines ? f.refine_points_world : f.points_world;
      const double w = use_lines ? f.refine_point_weight : f.point_weight;
      for (const auto& x : pts) {
        if (round > 0 && std::abs(cur.SignedDistance(x)) > gate_m) continue;
        problem.AddResidualBlock(
            CylinderPointDistanceCost::Create(x, cur.point, e1, e2, w),
            new ceres::HuberLoss(2.0 * sigma_d * w), axis, offset, &radius);
        ++n;
      }
      if (!use_lines || !f.has_lines) continue;
      for (int side = 0; side < 2; ++side) {
        // The 2D term of Eq. (4) in world coordinates, by the segment's
        // ends (world_boundary_cost_functions.h).
        problem.AddResidualBlock(
            WorldCylinderBoundaryEndsCost::Create(
                side == 0 ? f.n_a : f.n_b,
                side == 0 ? std::array<Eigen::Vector3d, 2>{f.a_top, f.a_bottom}
                          : std::array<Eigen::Vector3d, 2>{f.b_top, f.b_bottom},
                f.cam_from_world, cur.point, e1, e2, f.sqrt_lambda),
            new ceres::CauchyLoss(kLineLossScale), axis, offset, &radius);
      }
    }
    if (n < 10) return false;
    problem.SetManifold(axis, new ceres::SphereManifold<3>());
    if (use_lines) problem.SetParameterBlockConstant(axis);
    problem.SetParameterLowerBound(&radius, 0, min_radius);
    problem.SetParameterUpperBound(&radius, 0, max_radius);
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::DENSE_QR;
    so.max_num_iterations = 100;
    so.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    if (!summary.IsSolutionUsable()) return false;
    cur.axis = Eigen::Vector3d(axis[0], axis[1], axis[2]).normalized();
    cur.point = cur.point + offset[0] * e1 + offset[1] * e2;
    cur.radius = radius;
  }
  *cyl = cur;
  return true;
}

struct TrunkJob {
  size_t frame = 0;
  const LabelMeShape* shape = nullptr;
};

struct TrunkJobResult {
  TrunkFrameRecord record;
  std::vector<Eigen::Vector3d> inliers_camera;
  // Points of the refinement (inliers, without the boundary margin when the
  // lines are used) and the observed lines, for the joint refit.
  std::vector<Eigen::Vector3d> refine_camera;
  bool has_lines = false;
  Eigen::Vector3d n_a = Eigen::Vector3d::Zero(), n_b = Eigen::Vector3d::Zero();
  Eigen::Vector3d a_top, a_bottom, b_top, b_bottom;  // unit rays, camera
  std::exception_ptr error;
};

}  // namespace

void SideExtractionOptions::Check() const {
  trunk.Check();
  ground.Check();
  RequireOption(measurement_height_m > 0, "SideExtractionOptions",
                "measurement_height_m", "must be > 0");
  RequireOption(max_neighbor_gap >= 1, "SideExtractionOptions",
                "max_neighbor_gap", "must be >= 1");
  RequireOption(max_frame_radius_deviation > 0, "SideExtractionOptions",
                "max_frame_radius_deviation", "must be > 0");
  RequireOption(max_frame_axis_offset_m > 0, "SideExtractionOptions",
                "max_frame_axis_offset_m", "must be > 0");
  RequireOption(ground_max_axis_distance_m > 0, "SideExtractionOptions",
                "ground_max_axis_distance_m", "must be > 0");
  RequireOption(ground_noise_sigmas >= 0, "SideExtractionOptions",
                "ground_noise_sigmas", "must be >= 0");
  RequireOption(max_ground_points_per_frame >= 100, "SideExtractionOptions",
                "max_ground_points_per_frame", "must be >= 100");
  RequireOption(max_observation_points >= 1, "SideExtractionOptions",
                "max_observation_points", "must be >= 1");
  RequireOption(num_threads >= 1, "SideExtractionOptions", "num_threads",
                "must be >= 1");
  poles.Check();
  trellis.Check();
  RequireOption(pole_frame_stride >= 1, "SideExtractionOptions",
                "pole_frame_stride", "must be >= 1");
  RequireOption(pole_pixel_stride >= 1, "SideExtractionOptions",
                "pole_pixel_stride", "must be >= 1");
  RequireOption(pole_max_points >= 1000, "SideExtractionOptions",
                "pole_max_points", "must be >= 1000");
}

double TrunkDepthSigma(const TrunkFitOptions& options, double z_m) {
  return std::max(options.min_depth_sigma_m,
                  options.depth_sigma_at_1m_m * z_m * z_m);
}

SideExtractionResult ExtractSideSemantics(
    const SideExtractionInput& input, const SideExtractionOptions& options) {
  options.Check();
  if (input.side != "front" && input.side != "back") {
    throw std::invalid_argument("side extraction: side must be front or back");
  }
  if (input.camera.width <= 0 || input.camera.height <= 0) {
    throw std::invalid_argument("side extraction: camera without size");
  }
  if (!input.load_depth || !input.load_color) {
    throw std::invalid_argument("side extraction: no depth / colour loader");
  }
  const std::vector<SideFrame>& frames = input.frames;
  SideExtractionResult result;
  result.semantics.side = input.side;
  result.num_frames = static_cast<int>(frames.size());

  // Trunk polygons of every tree by frame (annotated and proposals), the
  // jobs (annotated polygons) and the ground frames.
  std::map<std::string, std::map<size_t, const LabelMeShape*>> polygons;
  std::map<std::string, std::vector<std::pair<size_t, const LabelMeShape*>>>
      ground_shapes;
  std::vector<TrunkJob> jobs;
  std::set<std::string> tree_ids;
  for (size_t i = 0; i < frames.size(); ++i) {
    if (frames[i].world_from_camera) ++result.num_registered;
    if (!frames[i].annotation) continue;
    bool annotated = false;
    for (const LabelMeShape& s : frames[i].annotation->shapes) {
      if (s.kind == AnnotationKind::kTrunk) {
        polygons[s.tree_id].emplace(i, &s);  // first polygon of a tree wins
        if (!s.is_proposal) {
          jobs.push_back({i, &s});
          tree_ids.insert(s.tree_id);
          annotated = true;
        }
      } else if (s.kind == AnnotationKind::kGround) {
        ground_shapes[s.tree_id].emplace_back(i, &s);
        tree_ids.insert(s.tree_id);
        annotated = true;
      }
    }
    if (annotated) ++result.num_annotated;
  }

  // Steps 1-2 per annotated trunk frame.
  std::vector<TrunkJobResult> job_results(jobs.size());
  const auto run_job = [&](size_t k) {
    const TrunkJob& job = jobs[k];
    TrunkJobResult& out = job_results[k];
    TrunkFrameRecord& rec = out.record;
    const SideFrame& frame = frames[job.frame];
    rec.frame_index = job.frame;
    rec.stem = frame.stem;
    rec.tree_id = job.shape->tree_id;
    if (!frame.world_from_camera) {
      rec.status = "unregistered";
      rec.message = "frame not registered in the model";
      return;
    }
    const Rigid3d& world_from_c = *frame.world_from_camera;
    TrunkFrameInput in;
    in.camera = input.camera;
    in.polygon = job.shape->points;
    if (options.use_neighbor_masks) {
      const auto& tree_polys = polygons[rec.tree_id];
      for (const int dir : {-1, +1}) {
        for (int d = 1; d <= options.max_neighbor_gap; ++d) {
          const long j = static_cast<long>(job.frame) + dir * d;
          if (j < 0 || j >= static_cast<long>(frames.size())) break;
          const auto it = tree_polys.find(static_cast<size_t>(j));
          if (it == tree_polys.end() || !frames[j].world_from_camera) continue;
          TrunkNeighborMask n;
          n.camera = input.camera;
          n.neighbor_from_frame =
              frames[j].world_from_camera->Inverse() * world_from_c;
          n.polygon = it->second->points;
          in.neighbors.push_back(n);
          break;
        }
      }
    }
    rec.num_neighbor_masks = static_cast<int>(in.neighbors.size());
    try {
      in.depth_m = input.load_depth(job.frame);
      if (options.trunk.use_2d_constraints) {
        in.color = input.load_color(job.frame);
      }
    } catch (...) {
      out.error = std::current_exception();
      return;
    }
    if (options.foreground_gate) {
      ApplyForegroundGate(in.polygon, options, &in.depth_m);
    }
    try {
      rec.fit = FitTrunkFrame(in, options.trunk);
    } catch (const std::invalid_argument& e) {
      rec.status = "invalid_polygon";
      rec.message = e.what();
      return;
    }
    rec.status = TrunkFitStatusName(rec.fit.status);
    rec.message = rec.fit.message;
    rec.has_cylinder = rec.fit.cylinder.radius > 0 &&
                       (rec.fit.status == TrunkFitStatus::kOk ||
                        rec.fit.status == TrunkFitStatus::kRadiusOutOfRange);
    if (!rec.has_cylinder) return;
    rec.cylinder_world = ToWorld(world_from_c, rec.fit.cylinder);
    // Observations: the trunk points within the inlier threshold.
    std::vector<Eigen::Vector3d> pts;
    std::vector<Eigen::Vector2i> px;
    ExtractTrunkPoints(in, options.trunk, &pts, &px);
    const double threshold =
        options.trunk.inlier_sigmas * rec.fit.depth_sigma_m;
    const bool lines =
        options.trunk.use_2d_constraints && rec.fit.lines.found();
    Eigen::Vector2d inside = Eigen::Vector2d::Zero();
    for (const auto& p : px) inside += p.cast<double>();
    if (!px.empty()) inside /= static_cast<double>(px.size());
    for (size_t k = 0; k < pts.size(); ++k) {
      const Eigen::Vector3d& x = pts[k];
      if (!(std::abs(rec.fit.cylinder.SignedDistance(x)) < threshold)) continue;
      out.inliers_camera.push_back(x);
      if (lines && options.trunk.edge_margin_fraction > 0) {
        const Eigen::Vector3d h(px[k].x(), px[k].y(), 1.0);
        const double da = std::abs(rec.fit.lines.left.line.dot(h));
        const double db = std::abs(rec.fit.lines.right.line.dot(h));
        if (std::min(da, db) < options.trunk.edge_margin_fraction * (da + db)) {
          continue;
        }
      }
      out.refine_camera.push_back(x);
    }
    if (lines) {
      out.has_lines = true;
      out.n_a = InterpretationPlaneNormal(input.camera, rec.fit.lines.left.top,
                                          rec.fit.lines.left.bottom, inside);
      out.n_b = InterpretationPlaneNormal(input.camera, rec.fit.lines.right.top,
                                          rec.fit.lines.right.bottom, inside);
      const auto ray = [&](const Eigen::Vector2d& px) {
        const Eigen::Vector2d xy = input.camera.CameraFromImage(px);
        return Eigen::Vector3d(xy.x(), xy.y(), 1.0).normalized();
      };
      out.a_top = ray(rec.fit.lines.left.top);
      out.a_bottom = ray(rec.fit.lines.left.bottom);
      out.b_top = ray(rec.fit.lines.right.top);
      out.b_bottom = ray(rec.fit.lines.right.bottom);
    }
  };
  ParallelFor(static_cast<int>(jobs.size()), options.num_threads,
              [&](int, int begin, int end) {
                for (int k = begin; k < end; ++k) {
                  try {
                    run_job(static_cast<size_t>(k));
                  } catch (...) {
                    job_results[k].error = std::current_exception();
                  }
                }
              });
  for (const auto& r : job_results) {
    if (r.error) std::rethrow_exception(r.error);
  }

  // Trees.
  std::map<std::string, TreeExtraction> trees;
  std::map<std::string, std::vector<const TrunkJobResult*>> tree_jobs;
  for (const std::string& id : tree_ids) trees[id].tree_id = id;
  for (const auto& r : job_results) {
    tree_jobs[r.record.tree_id].push_back(&r);
    result.missing_neighbor_masks +=
        r.record.status == "unregistered" ? 0 : 2 - r.record.num_neighbor_masks;
  }
  for (size_t i = 0; i < frames.size(); ++i) {
    if (!frames[i].world_from_camera && frames[i].annotation) {
      for (const LabelMeShape& s : frames[i].annotation->shapes) {
        if (s.kind == AnnotationKind::kGround) ++result.skipped["unregistered"];
      }
    }
  }

  // Step 3: one cylinder per tree.
  for (auto& [id, tree] : trees) {
    const auto it = tree_jobs.find(id);
    if (it == tree_jobs.end()) {
      tree.trunk_status = "no_trunk_annotation";
      continue;
    }
    for (const TrunkJobResult* r : it->second) tree.frames.push_back(r->record);
    std::vector<size_t> ok;
    for (size_t f = 0; f < tree.frames.size(); ++f) {
      if (tree.frames[f].status == "ok") ok.push_back(f);
    }
    // Frames fitted by the nine-point fallback (their pixels had too few
    // normals) are poorer: used only when no frame of the tree was fitted
    // with normals. On the 320x240 `tiny` rows they find trunks that are
    // otherwise missing, but joined to normal fits they made a diameter
    // worse (back T-03 of seed 4: -3.7 mm -> +15.3 mm).
    const bool any_with_normals = std::any_of(
        ok.begin(), ok.end(), [&frames = tree.frames](size_t f) {
          // (An init-capture: clang 14 cannot capture a structured binding.)
          return !frames[f].fit.ransac_nine_point_fallback;
        });
    if (any_with_normals) {
      std::vector<size_t> kept;
      for (size_t f : ok) {
        if (tree.frames[f].fit.ransac_nine_point_fallback) {
          tree.frames[f].status = "unused_nine_point";
        } else {
          kept.push_back(f);
        }
      }
      ok.swap(kept);
    }
    if (ok.empty()) {
      tree.trunk_status = "no_frame_fit";
      continue;
    }
    // (a) Radius consensus.
    std::vector<double> radii;
    for (size_t f : ok) radii.push_back(tree.frames[f].cylinder_world.radius);
    const double r_med = Median(radii);
    std::vector<size_t> keep;
    for (size_t f : ok) {
      if (std::abs(tree.frames[f].cylinder_world.radius - r_med) <=
          options.max_frame_radius_deviation * r_med) {
        keep.push_back(f);
      } else {
        tree.frames[f].status = "rejected_radius";
      }
    }
    // (b) Initial axis: the cameras' mean up direction (-y) over the kept
    // frames (a trunk stands within ~20 degrees of it in a hand-held
    // capture). Not the frames' own axes: see the header.
    Eigen::Vector3d up = Eigen::Vector3d::Zero();
    for (size_t f : keep) {
      const TrunkFrameRecord& fr = tree.frames[f];
      up += frames[fr.frame_index].world_from_camera->RotationMatrix() *
            Eigen::Vector3d(0, -1, 0);
    }
    const Eigen::Vector3d a0 = up.normalized();
    // (c) Axis points (each frame's inlier centroid foot, in the band):
    // drop frames off the median line.
    Eigen::Vector3d med;
    for (int d = 0; d < 3; ++d) {
      std::vector<double> v;
      for (size_t f : keep) v.push_back(tree.frames[f].cylinder_world.point(d));
      med(d) = Median(v);
    }
    std::vector<size_t> used;
    for (size_t f : keep) {
      const Eigen::Vector3d d = tree.frames[f].cylinder_world.point - med;
      if ((d - d.dot(a0) * a0).norm() <= options.max_frame_axis_offset_m) {
        used.push_back(f);
      } else {
        tree.frames[f].status = "rejected_offset";
      }
    }
    if (used.empty()) {  // the median frame always passes; kept for safety
      tree.trunk_status = "no_frame_fit";
      continue;
    }
    // (d) Initial radius = median of the kept frames' radii, point = mean
    // of their axis points; then the joint refit over the kept frames:
    // depth only (axis, position, radius), then, with the 2D constraints,
    // their boundary lines added with the axis held (radius, position).
    Cylinder init;
    init.axis = a0;
    init.point = Eigen::Vector3d::Zero();
    std::vector<double> used_radii, sigmas;
    std::vector<JointFrame> joint;
    for (size_t f : used) {
      TrunkFrameRecord& fr = tree.frames[f];
      fr.used = true;
      init.point += fr.cylinder_world.point;
      used_radii.push_back(fr.cylinder_world.radius);
      sigmas.push_back(fr.fit.depth_sigma_m);
      const Rigid3d& pose = *frames[fr.frame_index].world_from_camera;
      for (const TrunkJobResult* r : it->second) {
        if (r->record.frame_index != fr.frame_index) continue;
        JointFrame jf;
        jf.cam_from_world = pose.Inverse();
        for (const auto& x : r->inliers_camera)
          jf.points_world.push_back(pose * x);
        for (const auto& x : r->refine_camera) {
          jf.refine_points_world.push_back(pose * x);
        }
        const auto weight = [&](size_t n) {
          return std::sqrt(options.trunk.depth_effective_samples /
                           std::max<double>(1.0, static_cast<double>(n))) /
                 fr.fit.depth_sigma_m;
        };
        jf.point_weight = weight(jf.points_world.size());
        jf.refine_point_weight = weight(jf.refine_points_world.size());
        jf.has_lines = r->has_lines;
        jf.n_a = r->n_a;
        jf.n_b = r->n_b;
        jf.a_top = r->a_top;
        jf.a_bottom = r->a_bottom;
        jf.b_top = r->b_top;
        jf.b_bottom = r->b_bottom;
        jf.sqrt_lambda = input.camera.FocalX() / options.trunk.edge_sigma_px;
        joint.push_back(std::move(jf));
      }
    }
    init.point /= static_cast<double>(used.size());
    init.radius = Median(used_radii);
    tree.frames_used = static_cast<int>(used.size());
    tree.cylinder = init;
    if (options.joint_refit) {
      const double sigma = Median(sigmas);
      const double gate = options.trunk.inlier_sigmas * sigma;
      const double rmin = options.trunk.ransac.min_radius_m;
      const double rmax = options.trunk.ransac.max_radius_m;
      // Stage 1: depth only (the pooled views fix the axis); stage 2: with
      // the boundary lines (robust loss), which fix the radius.
      Cylinder c = init;
      bool ok_refit = JointRefit(joint, false, sigma, gate, rmin, rmax, &c);
      if (ok_refit && options.trunk.use_2d_constraints) {
        ok_refit = JointRefit(joint, true, sigma, gate, rmin, rmax, &c);
      }
      if (ok_refit) {
        std::vector<Eigen::Vector3d> all;
        for (const JointFrame& jf : joint) {
          for (const auto& x : jf.points_world) {
            if (std::abs(c.SignedDistance(x)) <
                options.trunk.inlier_sigmas * sigma) {
              all.push_back(x);
            }
          }
        }
        Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
        for (const auto& x : all) centroid += x;
        if (!all.empty()) {
          c = CanonicalCylinder(c, centroid / static_cast<double>(all.size()));
        }
        tree.cylinder = c;
        tree.joint_refit_ok = true;
      }
    }
    if (tree.cylinder.axis.dot(a0) < 0) tree.cylinder.axis *= -1.0;
    for (TrunkFrameRecord& fr : tree.frames) {
      if (fr.has_cylinder) {
        fr.axis_to_tree_deg =
            LineAngleDeg(fr.cylinder_world.axis, tree.cylinder.axis);
      }
    }
    tree.has_cylinder = true;
    tree.trunk_status = "ok";
  }

  for (const auto& [id, tree] : trees) {
    for (const TrunkFrameRecord& f : tree.frames) {
      if (f.status != "ok") ++result.skipped[f.status];
    }
  }

  // The side's mean trunk axis (prior for trees without a trunk fit).
  Eigen::Vector3d side_axis = Eigen::Vector3d::Zero();
  for (const auto& [id, tree] : trees) {
    if (!tree.has_cylinder) continue;
    side_axis += side_axis.dot(tree.cylinder.axis) < 0 ? -tree.cylinder.axis
                                                       : tree.cylinder.axis;
  }

  // Step 4: local grounds.
  std::map<std::string, std::vector<ObjectObservation>> ground_obs;
  for (auto& [id, tree] : trees) {
    const auto git = ground_shapes.find(id);
    if (git == ground_shapes.end()) {
      tree.ground_status = "no_ground_annotation";
      continue;
    }
    std::vector<std::pair<size_t, const LabelMeShape*>> gframes;
    for (const auto& g : git->second) {
      if (frames[g.first].world_from_camera) gframes.push_back(g);
    }
    if (gframes.empty()) {
      tree.ground_status = "unregistered";
      continue;
    }
    // Prior.
    Eigen::Vector3d prior = Eigen::Vector3d::Zero();
    if (options.use_ground_prior && !options.ground_prior_from_frame &&
        tree.has_cylinder) {
      prior = tree.cylinder.axis;
      tree.ground_prior = "tree_axis";
    } else if (options.use_ground_prior) {
      std::vector<double> idx;
      for (const auto& g : gframes) idx.push_back(static_cast<double>(g.first));
      const double centre = Median(idx);
      double best = 1e300;
      for (const TrunkFrameRecord& f : tree.frames) {
        if (!f.used) continue;
        const double d = std::abs(static_cast<double>(f.frame_index) - centre);
        if (d < best) {
          best = d;
          prior = f.cylinder_world.axis;
          tree.ground_prior = "frame " + f.stem;
        }
      }
      if (prior.norm() == 0 && side_axis.norm() > 0) {
        prior = side_axis.normalized();
        tree.ground_prior = "side_mean_axis";
      }
      if (prior.norm() == 0) {
        tree.ground_status = "no_trunk_prior";
        tree.ground_prior = "none";
        continue;
      }
    } else {
      for (const auto& g : gframes) {
        prior += frames[g.first].world_from_camera->RotationMatrix() *
                 Eigen::Vector3d(0, -1, 0);
      }
      tree.ground_prior = "camera_up";
    }
    // Points.
    std::vector<Eigen::Vector3d> world_pts;
    std::vector<size_t> pt_frame;  // index into gframes
    std::vector<double> zs;
    for (size_t g = 0; g < gframes.size(); ++g) {
      const size_t fi = gframes[g].first;
      const Rigid3d& pose = *frames[fi].world_from_camera;
      const cv::Mat depth = input.load_depth(fi);
      std::vector<Eigen::Vector2d> poly;
      if (options.ground_region == GroundRegion::kShape) {
        poly = GroundShapePolygon(*gframes[g].second);
      }
      cv::Mat mask;
      if (!poly.empty()) {
        mask = PolygonMask(ClipPolygonToImage(poly, depth.cols, depth.rows),
                           depth.size());
      } else {
        mask = cv::Mat(depth.size(), CV_8U, cv::Scalar(255));
      }
      const int count = cv::countNonZero(mask);
      const int stride = std::max(
          1, static_cast<int>(
                 std::ceil(std::sqrt(static_cast<double>(count) /
                                     options.max_ground_points_per_frame))));
      for (int v = 0; v < depth.rows; v += stride) {
        for (int u = 0; u < depth.cols; u += stride) {
          if (!mask.at<uint8_t>(v, u)) continue;
          const double z = depth.at<float>(v, u);
          if (!(z >= options.trunk.min_depth_m &&
                z <= options.trunk.max_depth_m)) {
            continue;
          }
          const Eigen::Vector3d xc =
              BackProjectDepthPixel(input.camera, Eigen::Vector2d(u, v), z);
          const Eigen::Vector3d xw = pose * xc;
          if (tree.has_cylinder) {
            const Eigen::Vector3d d = xw - tree.cylinder.point;
            const double r =
                (d - d.dot(tree.cylinder.axis) * tree.cylinder.axis).norm();
            if (r > options.ground_max_axis_distance_m) continue;
          }
          world_pts.push_back(xw);
          pt_frame.push_back(g);
          zs.push_back(z);
        }
      }
      tree.ground_frames.push_back(frames[fi].stem);
    }
    tree.ground_points = static_cast<int>(world_pts.size());
    GroundPlaneOptions go = options.ground;
    const double sigma = TrunkDepthSigma(options.trunk, Median(zs));
    go.inlier_threshold_m =
        std::max(go.inlier_threshold_m, options.ground_noise_sigmas * sigma);
    go.boundary_threshold_m =
        std::max(go.boundary_threshold_m, options.ground_noise_sigmas * sigma);
    if (!options.use_ground_prior) {
      go.use_axis_prior = false;
      go.use_boundary_condition = false;
    }
    tree.ground_inlier_threshold_m = go.inlier_threshold_m;
    tree.ground = EstimateGroundPlane(world_pts, prior, go);
    tree.ground_status = GroundPlaneStatusName(tree.ground.status);
    if (tree.ground.status != GroundPlaneStatus::kOk) continue;
    if (tree.has_cylinder) {
      tree.ground_tilt_deg =
          AngleDeg(tree.ground.plane.normal, tree.cylinder.axis);
    }
    // Observations: inliers per frame, camera coordinates.
    std::vector<std::vector<Eigen::Vector3d>> per_frame(gframes.size());
    for (size_t k = 0; k < world_pts.size(); ++k) {
      if (std::abs(tree.ground.plane.SignedDistance(world_pts[k])) <
          go.inlier_threshold_m) {
        per_frame[pt_frame[k]].push_back(world_pts[k]);
      }
    }
    for (size_t g = 0; g < gframes.size(); ++g) {
      const SideFrame& f = frames[gframes[g].first];
      const Rigid3d cam_from_world = f.world_from_camera->Inverse();
      ObjectObservation o;
      o.image_name = f.image_name;
      for (const auto& x :
           SubsampleEvenly(per_frame[g], options.max_observation_points)) {
        o.points_in_camera.push_back(cam_from_world * x);
      }
      if (!o.points_in_camera.empty()) ground_obs[id].push_back(std::move(o));
    }
  }

  // Step 5: the trunk point at the measurement height; then the objects.
  for (auto& [id, tree] : trees) {
    if (tree.has_cylinder && tree.ground_status == "ok") {
      const Plane& p = tree.ground.plane;
      const double den = p.normal.dot(tree.cylinder.axis);
      if (std::abs(den) > 0.5) {  // axis within 60 degrees of the normal
        const Eigen::Vector3d base =
            tree.cylinder.point +
            (p.normal.dot(p.point - tree.cylinder.point) / den) *
                tree.cylinder.axis;
        tree.cylinder.point =
            base + options.measurement_height_m * tree.cylinder.axis;
        tree.measurement_height_m = options.measurement_height_m;
      }
    }
    if (tree.has_cylinder) {
      TrunkObject t;
      t.tree_id = id;
      t.cylinder = tree.cylinder;
      t.measurement_height_m = tree.measurement_height_m;
      t.status = tree.trunk_status;
      const auto jit = tree_jobs.find(id);
      for (const TrunkFrameRecord& f : tree.frames) {
        if (!f.has_cylinder) continue;
        TrunkFrameFit ff;
        ff.image_name = frames[f.frame_index].image_name;
        ff.cylinder = f.cylinder_world;
        ff.height_min = f.fit.axial_min_m;
        ff.height_max = f.fit.axial_max_m;
        ff.num_inliers = static_cast<size_t>(f.fit.num_inliers);
        ff.rms_point_m = f.fit.rms_distance_m;
        ff.status = f.status;
        t.frame_fits.push_back(ff);
        if (!f.used) continue;
        for (const TrunkJobResult* r : jit->second) {
          if (r->record.frame_index != f.frame_index) continue;
          ObjectObservation o;
          o.image_name = ff.image_name;
          o.points_in_camera = SubsampleEvenly(r->inliers_camera,
                                               options.max_observation_points);
          if (!o.points_in_camera.empty()) t.observations.push_back(o);
        }
      }
      result.semantics.trunks.push_back(std::move(t));
    }
    if (tree.ground_status != "no_ground_annotation") {
      GroundObject g;
      g.tree_id = id;
      g.status = tree.ground_status;
      if (tree.ground_status == "ok") {
        g.plane = tree.ground.plane;
        g.t_s = tree.ground.boundary_threshold_m;
        g.observations = ground_obs[id];
      }
      result.semantics.grounds.push_back(std::move(g));
    }
    result.trees.push_back(tree);
  }

  // Steps 7 and 8: trellis poles and the wires' plane, from one sample of
  // the side's depth points.
  if (options.detect_poles || options.detect_trellis_plane) {
    std::vector<Eigen::Vector3d> trunk_points;
    for (const TreeExtraction& t : result.trees) {
      if (t.has_cylinder) trunk_points.push_back(t.cylinder.point);
    }
    std::vector<Eigen::Vector3d> pts;
    if (trunk_points.size() >= 2 && side_axis.norm() > 0) {
      // A long row: fewer frames, so that at most pole_max_points are read.
      const double per_frame =
          std::ceil(input.camera.width / double(options.pole_pixel_stride)) *
          std::ceil(input.camera.height / double(options.pole_pixel_stride));
      const int stride = std::max(
          options.pole_frame_stride,
          static_cast<int>(std::ceil(result.num_registered * per_frame /
                                     options.pole_max_points)));
      int k = 0;
      for (size_t fi = 0; fi < frames.size(); ++fi) {
        if (!frames[fi].world_from_camera) continue;
        if (k++ % stride != 0) continue;
        const Rigid3d& pose = *frames[fi].world_from_camera;
        const cv::Mat depth = input.load_depth(fi);
        for (int v = 0; v < depth.rows; v += options.pole_pixel_stride) {
          for (int u = 0; u < depth.cols; u += options.pole_pixel_stride) {
            const double z = depth.at<float>(v, u);
            if (!(z >= options.trunk.min_depth_m &&
                  z <= options.trunk.max_depth_m)) {
              continue;
            }
            pts.push_back(pose * BackProjectDepthPixel(
                                     input.camera, Eigen::Vector2d(u, v), z));
          }
        }
      }
    }
    if (options.detect_poles) {
      result.semantics.poles =
          DetectTrellisPoles(pts, side_axis.normalized(), trunk_points,
                             options.poles, &result.poles);
    }
    if (options.detect_trellis_plane && side_axis.norm() > 0) {
      result.trellis = DetectTrellisPlane(pts, side_axis.normalized(),
                                          trunk_points, options.trellis);
      if (result.trellis.found) {
        TrellisPlaneObject t;
        t.plane = result.trellis.plane;
        t.tilt_sigma_rad = result.trellis.tilt_sigma_rad;
        t.yaw_sigma_rad = result.trellis.yaw_sigma_rad;
        t.num_wire_points = result.trellis.num_wire_points;
        t.rms_m = result.trellis.rms_m;
        t.along_span_m = result.trellis.along_span_m;
        t.height_span_m = result.trellis.height_span_m;
        result.semantics.trellis_plane = t;
      }
    }
  }
  return result;
}

std::string SideExtractionReportJson(const SideExtractionResult& r,
                                     const SideExtractionOptions& o) {
  using Json = nlohmann::ordered_json;
  const auto vec = [](const Eigen::Vector3d& v) {
    return Json::array({v.x(), v.y(), v.z()});
  };
  Json j;
  j["side"] = r.semantics.side;
  j["options"] = {
      {"use_2d_constraints", o.trunk.use_2d_constraints},
      {"use_ground_prior", o.use_ground_prior},
      {"use_neighbor_masks", o.use_neighbor_masks},
      {"foreground_gate", o.foreground_gate},
      {"joint_refit", o.joint_refit},
      {"ground_prior_from_frame", o.ground_prior_from_frame},
      {"measurement_height_m", o.measurement_height_m},
      {"depth_sigma_at_1m_m", o.trunk.depth_sigma_at_1m_m},
      {"ground_region",
       o.ground_region == GroundRegion::kShape ? "shape" : "frame"}};
  j["num_frames"] = r.num_frames;
  j["num_registered"] = r.num_registered;
  j["num_annotated"] = r.num_annotated;
  j["missing_neighbor_masks"] = r.missing_neighbor_masks;
  j["skipped"] = Json::object();
  for (const auto& [k, v] : r.skipped) j["skipped"][k] = v;
  j["trellis_plane"] = {{"found", r.trellis.found},
                        {"corridor_points", r.trellis.num_corridor_points},
                        {"wire_points", r.trellis.num_wire_points},
                        {"along_span_m", r.trellis.along_span_m},
                        {"height_span_m", r.trellis.height_span_m},
                        {"rms_m", r.trellis.rms_m},
                        {"tilt_sigma_rad", r.trellis.tilt_sigma_rad},
                        {"yaw_sigma_rad", r.trellis.yaw_sigma_rad}};
  if (!r.trellis.found) j["trellis_plane"]["message"] = r.trellis.message;
  j["poles"] = {{"detected", r.semantics.poles.size()},
                {"corridor_points", r.poles.num_points},
                {"candidates", r.poles.num_candidates},
                {"rejected", r.poles.rejected}};
  if (!r.poles.message.empty()) j["poles"]["message"] = r.poles.message;
  j["poles"]["poles"] = Json::array();
  for (const PoleObject& p : r.semantics.poles) {
    j["poles"]["poles"].push_back(
        {{"id", p.id},
         {"point", vec(p.cylinder.point)},
         {"axis", vec(p.cylinder.axis)},
         {"diameter_m", 2 * p.cylinder.radius},
         {"length_m", p.height_max - p.height_min},
         {"num_inliers", p.num_inliers},
         {"rms_m", p.rms_m},
         {"coverage", p.coverage}});
  }
  j["trees"] = Json::array();
  for (const TreeExtraction& t : r.trees) {
    Json jt;
    jt["tree_id"] = t.tree_id;
    jt["trunk_status"] = t.trunk_status;
    jt["frames_used"] = t.frames_used;
    jt["joint_refit"] = t.joint_refit_ok;
    if (t.has_cylinder) {
      jt["diameter_m"] = 2 * t.cylinder.radius;
      jt["cylinder"] = {{"point", vec(t.cylinder.point)},
                        {"axis", vec(t.cylinder.axis)},
                        {"radius", t.cylinder.radius}};
    }
    if (t.measurement_height_m) {
      jt["measurement_height_m"] = *t.measurement_height_m;
    }
    jt["frames"] = Json::array();
    for (const TrunkFrameRecord& f : t.frames) {
      Json jf = {{"frame", f.stem},
                 {"status", f.status},
                 {"used", f.used},
                 {"neighbor_masks", f.num_neighbor_masks}};
      if (!f.message.empty()) jf["message"] = f.message;
      jf["num_points"] = f.fit.num_points;
      if (f.fit.ransac_nine_point_fallback) jf["nine_point_fallback"] = true;
      if (f.has_cylinder) {
        jf["diameter_m"] = f.fit.diameter_m();
        jf["axis_world"] = vec(f.cylinder_world.axis);
        jf["point_world"] = vec(f.cylinder_world.point);
        jf["num_inliers"] = f.fit.num_inliers;
        jf["rms_m"] = f.fit.rms_distance_m;
        jf["depth_sigma_m"] = f.fit.depth_sigma_m;
        jf["left_line_residual_px"] = f.fit.left_line_residual_px;
        jf["right_line_residual_px"] = f.fit.right_line_residual_px;
        jf["axis_to_tree_deg"] = f.axis_to_tree_deg;
        if (f.fit.lines.found()) {
          const auto px = [](const Eigen::Vector2d& p) {
            return Json::array({p.x(), p.y()});
          };
          jf["lines_px"] = {
              {"left", {px(f.fit.lines.left.top), px(f.fit.lines.left.bottom)}},
              {"right",
               {px(f.fit.lines.right.top), px(f.fit.lines.right.bottom)}}};
        }
      }
      jt["frames"].push_back(jf);
    }
    Json jg = {{"status", t.ground_status}};
    if (!t.ground_frames.empty()) {
      jg["frames"] = t.ground_frames;
      jg["prior"] = t.ground_prior;
      jg["num_points"] = t.ground_points;
      jg["inlier_threshold_m"] = t.ground_inlier_threshold_m;
    }
    if (t.ground_status == "ok") {
      jg["point"] = vec(t.ground.plane.point);
      jg["normal"] = vec(t.ground.plane.normal);
      jg["t_s"] = t.ground.boundary_threshold_m;
      jg["num_inliers"] = t.ground.num_inliers;
      jg["num_below"] = t.ground.num_below;
      jg["rms_m"] = t.ground.rms_distance_m;
      if (t.ground_tilt_deg >= 0) jg["tilt_to_axis_deg"] = t.ground_tilt_deg;
    }
    jt["ground"] = jg;
    j["trees"].push_back(jt);
  }
  return j.dump(1) + "\n";
}

}  // namespace treemorph
