#include "morphology/two_sided_trunk.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>

#include "colmap_ext/error.h"
#include "semantic/cylinder.h"

namespace treemorph {
namespace {

// One side's unknowns in one solve: axis (unit, on the sphere) and the
// origin's 2-dof offset from origin0 perpendicular to the initial axis.
struct SideBlock {
  const TwoSidedTrunkSideInput* input = nullptr;
  std::vector<TrunkEdgeFrame> frames;  // the edge frames in use
  Cylinder cylinder;  // current estimate (radius unused: shared)
  std::vector<Eigen::Vector3d> slice;
  Eigen::Vector3d origin0, e1, e2;
  double axis[3];
  double offset[2];
  int num_edge_terms = 0;
  std::string status;
};

std::vector<Eigen::Vector3d> SelectSlice(const TwoSidedTrunkSideInput& side,
                                         const Cylinder& cylinder,
                                         const Plane& ground, double h,
                                         double half_height, double gate_m,
                                         double max_arc_deg) {
  std::vector<Eigen::Vector3d> out;
  Eigen::Vector3d view = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& x : side.points) {
    if (!x.allFinite()) continue;
    const double s = HeightAlongAxis(cylinder, ground, x);
    if (std::abs(s - h) > half_height) continue;
    if (std::abs(cylinder.SignedDistance(x)) > gate_m) continue;
    out.push_back(x);
    const Eigen::Vector3d d = x - cylinder.point;
    const Eigen::Vector3d radial = d - d.dot(cylinder.axis) * cylinder.axis;
    if (radial.norm() > 0.0) view += radial.normalized();
  }
  if (max_arc_deg >= 90.0 || view.norm() == 0.0) return out;
  // The side's view direction: the mean radial direction of its points.
  view.normalize();
  const double min_cos = std::cos(max_arc_deg * M_PI / 180.0);
  std::vector<Eigen::Vector3d> central;
  for (const Eigen::Vector3d& x : out) {
    const Eigen::Vector3d d = x - cylinder.point;
    const Eigen::Vector3d radial = d - d.dot(cylinder.axis) * cylinder.axis;
    if (radial.norm() > 0.0 && radial.normalized().dot(view) >= min_cos)
      central.push_back(x);
  }
  return central;
}

struct SolveOutcome {
  bool ok = false;
  std::string status;
  double cost = 0.0;
  int iterations = 0;
};

// Eq. (8) over the given sides (one or two) with one shared radius.
// `first_gate_m` gates the first round (from the sides' current cylinders).
SolveOutcome SolveSharedRadius(std::vector<SideBlock*> sides, double* radius,
                               const Plane& ground, double h,
                               double first_gate_m,
                               const TwoSidedTrunkOptions& o) {
  SolveOutcome outcome;
  const double sigma = o.point_sigma_m;
  for (int round = 0; round < o.num_rounds; ++round) {
    const double gate = round == 0 ? first_gate_m : o.gate_sigmas * sigma;
    ceres::Problem problem;
    for (SideBlock* s : sides) {
      Cylinder c = s->cylinder;
      c.radius = *radius;
      s->slice = SelectSlice(*s->input, c, ground, h, o.slice_half_height_m,
                             gate, o.max_arc_deg);
      if (static_cast<int>(s->slice.size()) < o.min_points) {
        s->status = "too_few_points";
        outcome.status = "too_few_points";
        return outcome;
      }
      s->origin0 = c.point;
      OrthonormalBasis(c.axis, &s->e1, &s->e2);
      for (int i = 0; i < 3; ++i) s->axis[i] = c.axis(i);
      s->offset[0] = s->offset[1] = 0.0;
      const double w = std::sqrt(o.depth_effective_samples /
                                 static_cast<double>(s->slice.size())) /
                       sigma;
      for (const Eigen::Vector3d& x : s->slice) {
        problem.AddResidualBlock(
            CylinderPointDistanceCost::Create(x, s->origin0, s->e1, s->e2, w),
            new ceres::HuberLoss(o.huber_sigmas * sigma * w), s->axis,
            s->offset, radius);
      }
      s->num_edge_terms = 0;
      if (o.use_edges) {
        for (const TrunkEdgeFrame& f : s->frames) {
          // A camera inside the current cylinder sees no boundary.
          const Eigen::Vector3d centre = f.cam_from_world.Inverse().translation;
          if (!(c.SignedDistance(centre) > 0.0) || !(f.focal_px > 0.0))
            continue;
          const bool ends = o.edge_residual == "ends" &&
                            f.line_ends.size() == f.line_normals.size();
          for (size_t k = 0; k < f.line_normals.size(); ++k) {
            const double sqrt_lambda = f.focal_px / o.edge_sigma_px;
            ceres::CostFunction* cost =
                ends ? WorldCylinderBoundaryEndsCost::Create(
                           f.line_normals[k], f.line_ends[k], f.cam_from_world,
                           s->origin0, s->e1, s->e2, sqrt_lambda)
                     : WorldCylinderBoundaryLineCost::Create(
                           f.line_normals[k], f.cam_from_world, s->origin0,
                           s->e1, s->e2, sqrt_lambda);
            problem.AddResidualBlock(cost,
                                     new ceres::HuberLoss(o.huber_edge_sigmas),
                                     s->axis, s->offset, radius);
            ++s->num_edge_terms;
          }
        }
      }
      problem.SetManifold(s->axis, new ceres::SphereManifold<3>());
    }
    *radius = std::clamp(*radius, o.min_radius_m, o.max_radius_m);
    problem.SetParameterLowerBound(radius, 0, o.min_radius_m);
    problem.SetParameterUpperBound(radius, 0, o.max_radius_m);
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::DENSE_QR;
    so.max_num_iterations = o.max_num_iterations;
    so.logging_type = ceres::SILENT;
    so.num_threads = 1;
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    if (!summary.IsSolutionUsable() || !std::isfinite(*radius)) {
      outcome.status = "refine_failed";
      return outcome;
    }
    outcome.cost = summary.final_cost;
    outcome.iterations += static_cast<int>(summary.iterations.size());
    for (SideBlock* s : sides) {
      Eigen::Vector3d a(s->axis[0], s->axis[1], s->axis[2]);
      a.normalize();
      if (a.dot(ground.normal) < 0.0) a = -a;
      s->cylinder.axis = a;
      s->cylinder.point =
          s->origin0 + s->offset[0] * s->e1 + s->offset[1] * s->e2;
      s->cylinder.radius = *radius;
    }
  }
  const double eps = 1e-6;
  if (*radius <= o.min_radius_m + eps || *radius >= o.max_radius_m - eps) {
    outcome.status = "radius_out_of_range";
    return outcome;
  }
  for (SideBlock* s : sides) {
    s->cylinder.point = AxisPointAtHeight(s->cylinder, ground, h);
    s->status = "ok";
  }
  outcome.ok = true;
  outcome.status = "ok";
  return outcome;
}

double RmsDistance(const std::vector<Eigen::Vector3d>& pts, const Cylinder& c) {
  if (pts.empty()) return 0.0;
  double s2 = 0.0;
  for (const auto& x : pts) s2 += std::pow(c.SignedDistance(x), 2);
  return std::sqrt(s2 / pts.size());
}

// RMS line misfit of the side's frames for cylinder c, pixels (-1 if none).
double RmsEdgePx(const TwoSidedTrunkSideInput& side, const Cylinder& c) {
  Eigen::Vector3d e1, e2;
  OrthonormalBasis(c.axis, &e1, &e2);
  const double axis[3] = {c.axis.x(), c.axis.y(), c.axis.z()};
  const double offset[2] = {0.0, 0.0};
  double s2 = 0.0;
  int n = 0;
  for (const TrunkEdgeFrame& f : side.frames) {
    const bool ends = f.line_ends.size() == f.line_normals.size();
    for (size_t k = 0; k < f.line_normals.size(); ++k) {
      double r[3] = {0, 0, 0};
      if (ends) {  // mean square of the two ends' distances
        WorldCylinderBoundaryEndsCost cost(f.line_normals[k], f.line_ends[k],
                                           f.cam_from_world, c.point, e1, e2,
                                           f.focal_px);
        if (!cost(axis, offset, &c.radius, r)) continue;
        s2 += 0.5 * (r[0] * r[0] + r[1] * r[1]);
      } else {
        WorldCylinderBoundaryLineCost cost(f.line_normals[k], f.cam_from_world,
                                           c.point, e1, e2, f.focal_px);
        if (!cost(axis, offset, &c.radius, r)) continue;
        s2 += r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
      }
      ++n;
    }
  }
  return n > 0 ? std::sqrt(s2 / n) : -1.0;
}

// The lines of the frames that agree with cylinder c (depth-only fit): a
// line within edge_gate_m (at the trunk's distance) of the nearer projected
// boundary; two lines of one frame must match different boundaries.
std::vector<TrunkEdgeFrame> GateEdgeFrames(
    const std::vector<TrunkEdgeFrame>& frames, const Cylinder& c,
    const TwoSidedTrunkOptions& o, int* num_rejected) {
  std::vector<TrunkEdgeFrame> out;
  for (const TrunkEdgeFrame& f : frames) {
    const Eigen::Matrix3d r = f.cam_from_world.RotationMatrix();
    const Eigen::Vector3d a = r * c.axis, p = f.cam_from_world * c.point;
    const double dist = (p - p.dot(a) * a).norm();  // camera to axis
    double np[3], nm[3];
    const double pd[3] = {p.x(), p.y(), p.z()}, ad[3] = {a.x(), a.y(), a.z()};
    TrunkEdgeFrame kept = f;
    kept.line_normals.clear();
    kept.line_ends.clear();
    if (!CylinderBoundaryPlanes(ad, pd, c.radius, np, nm)) {
      *num_rejected += static_cast<int>(f.line_normals.size());
      continue;
    }
    const Eigen::Vector3d n_plus(np[0], np[1], np[2]),
        n_minus(nm[0], nm[1], nm[2]);
    std::vector<int> which;
    const bool centres = f.line_ends.size() == f.line_normals.size();
    for (size_t k = 0; k < f.line_normals.size(); ++k) {
      const Eigen::Vector3d& obs = f.line_normals[k];
      const double dp = (n_plus - obs).norm(), dm = (n_minus - obs).norm();
      const Eigen::Vector3d& n = dp <= dm ? n_plus : n_minus;
      // Angle of the segment's centre from the boundary plane, or the
      // normals' difference.
      const double angle = centres ? std::abs(std::asin(std::clamp(
                                         n.dot((f.line_ends[k][0].normalized() +
                                                f.line_ends[k][1].normalized())
                                                   .normalized()),
                                         -1.0, 1.0)))
                                   : std::min(dp, dm);
      if (angle * dist <= o.edge_gate_m) {
        kept.line_normals.push_back(obs);
        if (centres) kept.line_ends.push_back(f.line_ends[k]);
        which.push_back(dp <= dm ? 0 : 1);
      } else {
        ++*num_rejected;
      }
    }
    if (which.size() == 2 && which[0] == which[1]) {
      *num_rejected += 2;
      continue;
    }
    if (!kept.line_normals.empty()) out.push_back(kept);
  }
  return out;
}

void FitOneSide(const TwoSidedTrunkSideInput& in, const Plane& ground, double h,
                const TwoSidedTrunkOptions& o, TwoSidedTrunkSideResult* out,
                std::vector<TrunkEdgeFrame>* edge_frames) {
  edge_frames->clear();
  if (!in.initial) {
    out->status = "not_seen";
    return;
  }
  if (in.points.empty()) {
    out->status = "too_few_points";
    return;
  }
  SideBlock block;
  block.input = &in;
  block.cylinder = *in.initial;
  block.cylinder.axis.normalize();
  if (block.cylinder.axis.dot(ground.normal) < 0.0)
    block.cylinder.axis = -block.cylinder.axis;
  double radius = in.initial->radius > 0.0
                      ? in.initial->radius
                      : 0.5 * (o.min_radius_m + o.max_radius_m);
  // Depth only first; it gates the boundary lines.
  SolveOutcome r =
      SolveSharedRadius({&block}, &radius, ground, h, o.initial_gate_m, o);
  if (r.ok && o.use_edges && !in.frames.empty()) {
    block.cylinder.radius = radius;
    // The lines are gated against the depth-only cylinder. A depth-only fit
    // from one side's central arc is poorly conditioned in its radius; when
    // it runs off, NO line agrees with it, which would leave it
    // unconstrained. Then the lines are gated against the side's initial
    // cylinder instead (the per-frame fits of Eq. (4), which used the
    // lines), if more of them agree with that. (Only then: choosing the
    // gate that keeps more lines whenever they differ let a stray line in
    // on the synthetic rows, 9.4 -> 15.5 mm on one tree.)
    int rejected_depth = 0, rejected_initial = 0;
    block.frames = GateEdgeFrames(in.frames, block.cylinder, o, &rejected_depth);
    Cylinder initial = *in.initial;
    initial.axis.normalize();
    if (initial.axis.dot(ground.normal) < 0.0) initial.axis = -initial.axis;
    if (block.frames.empty() && initial.radius > 0.0) {
      std::vector<TrunkEdgeFrame> by_initial =
          GateEdgeFrames(in.frames, initial, o, &rejected_initial);
      if (rejected_initial < rejected_depth) {
        block.frames = std::move(by_initial);
        block.cylinder = initial;
        radius = std::clamp(initial.radius, o.min_radius_m, o.max_radius_m);
        out->edges_gated_by_initial = true;
        rejected_depth = rejected_initial;
      }
    }
    out->num_edge_rejected += rejected_depth;
    if (!block.frames.empty()) {
      r = SolveSharedRadius({&block}, &radius, ground, h,
                            o.gate_sigmas * o.point_sigma_m, o);
    }
  }
  *edge_frames = block.frames;
  out->num_slice_points = static_cast<int>(block.slice.size());
  out->num_edge_terms = block.num_edge_terms;
  block.cylinder.radius = radius;
  out->single_cylinder = block.cylinder;
  if (!r.ok) {
    out->status = r.status;
    return;
  }
  out->status = "ok";
  out->diameter_m = 2.0 * radius;
  out->rms_m = RmsDistance(block.slice, block.cylinder);
  TwoSidedTrunkSideInput used;
  used.frames = block.frames;
  out->rms_edge_px = RmsEdgePx(used, block.cylinder);
}

}  // namespace

void TwoSidedTrunkOptions::Check() const {
  RequireOption(slice_half_height_m > 0.0, "TwoSidedTrunkOptions",
                "slice_half_height_m", "must be > 0");
  RequireOption(point_sigma_m > 0.0, "TwoSidedTrunkOptions", "point_sigma_m",
                "must be > 0");
  RequireOption(huber_sigmas > 0.0, "TwoSidedTrunkOptions", "huber_sigmas",
                "must be > 0");
  RequireOption(depth_effective_samples > 0.0, "TwoSidedTrunkOptions",
                "depth_effective_samples", "must be > 0");
  RequireOption(edge_sigma_px > 0.0, "TwoSidedTrunkOptions", "edge_sigma_px",
                "must be > 0");
  RequireOption(huber_edge_sigmas > 0.0, "TwoSidedTrunkOptions",
                "huber_edge_sigmas", "must be > 0");
  RequireOption(edge_gate_m > 0.0, "TwoSidedTrunkOptions", "edge_gate_m",
                "must be > 0");
  RequireOption(edge_residual == "normal" || edge_residual == "ends",
                "TwoSidedTrunkOptions", "edge_residual",
                "must be \"normal\" or \"ends\"");
  RequireOption(max_arc_deg > 0.0 && max_arc_deg <= 90.0,
                "TwoSidedTrunkOptions", "max_arc_deg", "must be in (0, 90]");
  RequireOption(initial_gate_m > 0.0, "TwoSidedTrunkOptions", "initial_gate_m",
                "must be > 0");
  RequireOption(gate_sigmas > 0.0, "TwoSidedTrunkOptions", "gate_sigmas",
                "must be > 0");
  RequireOption(num_rounds >= 1, "TwoSidedTrunkOptions", "num_rounds",
                "must be >= 1");
  RequireOption(min_radius_m > 0.0, "TwoSidedTrunkOptions", "min_radius_m",
                "must be > 0");
  RequireOption(max_radius_m > min_radius_m, "TwoSidedTrunkOptions",
                "max_radius_m", "must be > min_radius_m");
  RequireOption(min_points >= 5, "TwoSidedTrunkOptions", "min_points",
                "must be >= 5");
  RequireOption(max_num_iterations >= 1, "TwoSidedTrunkOptions",
                "max_num_iterations", "must be >= 1");
}

double HeightAlongAxis(const Cylinder& trunk, const Plane& ground,
                       const Eigen::Vector3d& x) {
  const Eigen::Vector3d base = AxisPointAtHeight(trunk, ground, 0.0);
  return trunk.axis.dot(x - base);
}

Eigen::Vector3d AxisPointAtHeight(const Cylinder& trunk, const Plane& ground,
                                  double h) {
  const double denom = ground.normal.dot(trunk.axis);
  // An axis parallel to the ground has no base: use its own point.
  if (std::abs(denom) < 1e-9) return trunk.point + h * trunk.axis;
  const double s = -ground.SignedDistance(trunk.point) / denom;
  return trunk.point + (s + h) * trunk.axis;
}

TwoSidedTrunkResult FitTwoSidedTrunk(const TwoSidedTrunkInput& input,
                                     const TwoSidedTrunkOptions& options) {
  options.Check();
  if (std::abs(input.ground.normal.norm() - 1.0) > 1e-6) {
    throw std::invalid_argument("FitTwoSidedTrunk: ground normal not unit");
  }
  if (!(input.measurement_height_m >= 0.0)) {
    throw std::invalid_argument(
        "FitTwoSidedTrunk: measurement_height_m must be >= 0");
  }
  const Plane& g = input.ground;
  const double h = input.measurement_height_m;
  TwoSidedTrunkResult result;
  std::vector<TrunkEdgeFrame> edges_f, edges_b;
  FitOneSide(input.front, g, h, options, &result.front, &edges_f);
  FitOneSide(input.back, g, h, options, &result.back, &edges_b);
  const bool f = result.front.diameter_m.has_value();
  const bool b = result.back.diameter_m.has_value();
  if (!f && !b) {
    result.status = "no_side";
    return result;
  }
  if (f != b) {
    const TwoSidedTrunkSideResult& s = f ? result.front : result.back;
    result.status = "one_side_only";
    result.diameter_m = s.diameter_m;
    result.radius_m = s.single_cylinder.radius;
    result.trunk = s.single_cylinder;
    (f ? result.front : result.back).joint_cylinder = s.single_cylinder;
    return result;
  }

  // Both sides: the joint problem of Eq. (8), from the single fits.
  SideBlock front, back;
  front.input = &input.front;
  front.frames = edges_f;
  front.cylinder = result.front.single_cylinder;
  back.input = &input.back;
  back.frames = edges_b;
  back.cylinder = result.back.single_cylinder;
  double radius = 0.5 * (result.front.single_cylinder.radius +
                         result.back.single_cylinder.radius);
  const SolveOutcome r =
      SolveSharedRadius({&front, &back}, &radius, g, h,
                        options.gate_sigmas * options.point_sigma_m, options);
  if (!r.ok) {
    result.status = "joint_failed";
    radius = 0.5 * (result.front.single_cylinder.radius +
                    result.back.single_cylinder.radius);
    front.cylinder = result.front.single_cylinder;
    back.cylinder = result.back.single_cylinder;
  } else {
    result.status = "ok";
    result.final_cost = r.cost;
    result.num_iterations = r.iterations;
  }
  front.cylinder.radius = back.cylinder.radius = radius;
  result.front.joint_cylinder = front.cylinder;
  result.back.joint_cylinder = back.cylinder;
  result.radius_m = radius;
  result.diameter_m = 2.0 * radius;
  Eigen::Vector3d axis = front.cylinder.axis + back.cylinder.axis;
  axis.normalize();
  result.trunk.axis = axis;
  result.trunk.point = 0.5 * (front.cylinder.point + back.cylinder.point);
  result.trunk.radius = radius;
  // Axis distance at the measurement height (points are there already).
  const Eigen::Vector3d d = back.cylinder.point - front.cylinder.point;
  result.axis_offset_m = (d - d.dot(axis) * axis).norm();
  return result;
}

}  // namespace treemorph
