#include "semantic/trunk_fit.h"

#include <ceres/ceres.h>
#include <ceres/sphere_manifold.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "colmap_ext/error.h"
#include "colmap_ext/labelme.h"
#include "colmap_ext/row_dataset.h"
#include "semantic/cylinder.h"
#include "semantic/trunk_cost_functions.h"

namespace treemorph {
namespace {

// Even-odd point-in-polygon test.
bool InsidePolygon(const std::vector<Eigen::Vector2d>& poly,
                   const Eigen::Vector2d& p) {
  bool inside = false;
  for (size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    const Eigen::Vector2d& a = poly[i];
    const Eigen::Vector2d& b = poly[j];
    if ((a.y() > p.y()) != (b.y() > p.y())) {
      const double x =
          a.x() + (p.y() - a.y()) * (b.x() - a.x()) / (b.y() - a.y());
      if (p.x() < x) inside = !inside;
    }
  }
  return inside;
}

void CheckPolygon(const std::vector<Eigen::Vector2d>& polygon, int width,
                  int height, const std::string& what) {
  if (polygon.size() < 3) {
    throw std::invalid_argument(what + " has fewer than 3 points");
  }
  for (const auto& p : polygon) {
    if (!p.allFinite() || !IsInsideImage(p, width, height)) {
      throw std::invalid_argument(what + " has a point outside the image");
    }
  }
}

// Pixel line (a, b, c), a^2 + b^2 = 1, of an interpretation-plane normal
// (pinhole part of the camera).
Eigen::Vector3d PixelLineFromPlane(const CameraIntrinsics& camera,
                                   const Eigen::Vector3d& n) {
  Eigen::Vector3d l = camera.K().transpose().inverse() * n;
  const double s = std::hypot(l(0), l(1));
  return s > 0.0 ? Eigen::Vector3d(l / s) : l;
}

double SegmentToLinePx(const Eigen::Vector3d& l, const TrunkBoundaryLine& seg) {
  auto d = [&](const Eigen::Vector2d& p) {
    return std::abs(l(0) * p.x() + l(1) * p.y() + l(2));
  };
  return 0.5 * (d(seg.top) + d(seg.bottom));
}

// Smallest |n - observed| over the two cylinder boundaries: index 0 / 1.
int ClosestBoundary(const Eigen::Vector3d& np, const Eigen::Vector3d& nm,
                    const Eigen::Vector3d& observed, double* dist) {
  const double dp = (np - observed).norm(), dm = (nm - observed).norm();
  *dist = std::min(dp, dm);
  return dp <= dm ? 0 : 1;
}

struct Eq4Problem {
  const std::vector<Eigen::Vector3d>* points;
  double point_weight;  // 1 / (sigma_d sqrt(A))
  double huber_m;       // Huber transition in metres
  double gate_m;        // points further from the start are left out
  bool use_lines;
  bool use_a = true, use_b = true;  // per observed line
  Eigen::Vector3d n_a, n_b;
  // Observed segments' ends, normalised camera coordinates.
  Eigen::Vector2d a_start, a_end, b_start, b_end;
  double line_weight;  // 1 / (sqrt(2) sigma_pos), per pixel
  double min_radius, max_radius;
  int max_iterations;
  bool estimate_shift = false;
  double fx = 1.0;
};

bool SolveEq4(const Eq4Problem& p, Cylinder* cylinder, double* shift_px,
              double* final_cost, int* num_used) {
  Eigen::Vector3d e1, e2;
  OrthonormalBasis(cylinder->axis, &e1, &e2);
  const Eigen::Vector3d origin0 = cylinder->point;
  double axis[3] = {cylinder->axis.x(), cylinder->axis.y(), cylinder->axis.z()};
  double offset[2] = {0.0, 0.0};
  double radius = std::clamp(cylinder->radius, p.min_radius, p.max_radius);
  ceres::Problem problem;
  int used = 0;
  double shift = *shift_px;
  const Eigen::Vector3d ex = Eigen::Vector3d::UnitX();
  for (const auto& x : *p.points) {
    const Eigen::Vector3d xs = x + ex * (shift * x.z() / p.fx);
    if (std::abs(cylinder->SignedDistance(xs)) > p.gate_m) continue;
    if (p.estimate_shift) {
      problem.AddResidualBlock(CylinderShiftedPointDistanceCost::Create(
                                   x, p.fx, origin0, e1, e2, p.point_weight),
                               new ceres::HuberLoss(p.huber_m * p.point_weight),
                               axis, offset, &radius, &shift);
    } else {
      problem.AddResidualBlock(
          CylinderPointDistanceCost::Create(x, origin0, e1, e2, p.point_weight),
          new ceres::HuberLoss(p.huber_m * p.point_weight), axis, offset,
          &radius);
    }
    ++used;
  }
  *num_used = used;
  if (used < 5) return false;
  if (p.use_lines && p.use_a) {
    problem.AddResidualBlock(
        CylinderBoundarySegmentCost::Create(p.a_start, p.a_end, p.n_a, origin0,
                                            e1, e2, p.fx, p.line_weight),
        nullptr, axis, offset, &radius);
  }
  if (p.use_lines && p.use_b) {
    problem.AddResidualBlock(
        CylinderBoundarySegmentCost::Create(p.b_start, p.b_end, p.n_b, origin0,
                                            e1, e2, p.fx, p.line_weight),
        nullptr, axis, offset, &radius);
  }
  problem.SetManifold(axis, new ceres::SphereManifold<3>());
  problem.SetParameterLowerBound(&radius, 0, p.min_radius);
  problem.SetParameterUpperBound(&radius, 0, p.max_radius);
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = p.max_iterations;
  options.logging_type = ceres::SILENT;
  options.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  if (!summary.IsSolutionUsable()) return false;
  cylinder->axis = Eigen::Vector3d(axis[0], axis[1], axis[2]).normalized();
  cylinder->point = origin0 + offset[0] * e1 + offset[1] * e2;
  cylinder->radius = radius;
  *shift_px = shift;
  *final_cost = summary.final_cost;
  return true;
}

}  // namespace

const char* TrunkFitStatusName(TrunkFitStatus status) {
  switch (status) {
    case TrunkFitStatus::kOk:
      return "ok";
    case TrunkFitStatus::kTooFewPoints:
      return "too_few_points";
    case TrunkFitStatus::kNoEdges:
      return "no_edges";
    case TrunkFitStatus::kRansacFailed:
      return "ransac_failed";
    case TrunkFitStatus::kRadiusOutOfRange:
      return "radius_out_of_range";
    case TrunkFitStatus::kRefineFailed:
      return "refine_failed";
  }
  return "unknown";
}

void TrunkFitOptions::Check() const {
  RequireOption(depth_sigma_at_1m_m > 0.0, "TrunkFitOptions",
                "depth_sigma_at_1m_m", "must be > 0");
  RequireOption(min_depth_sigma_m > 0.0, "TrunkFitOptions", "min_depth_sigma_m",
                "must be > 0");
  RequireOption(inlier_sigmas > 0.0, "TrunkFitOptions", "inlier_sigmas",
                "must be > 0");
  RequireOption(min_depth_m > 0.0 && max_depth_m > min_depth_m,
                "TrunkFitOptions", "max_depth_m", "must be > min_depth_m > 0");
  RequireOption(normal_half_window_px >= 1, "TrunkFitOptions",
                "normal_half_window_px", "must be >= 1");
  RequireOption(normal_max_jump_sigmas > 0.0, "TrunkFitOptions",
                "normal_max_jump_sigmas", "must be > 0");
  RequireOption(depth_effective_samples > 0.0, "TrunkFitOptions",
                "depth_effective_samples", "must be > 0");
  RequireOption(edge_sigma_px > 0.0, "TrunkFitOptions", "edge_sigma_px",
                "must be > 0");
  RequireOption(line_max_angle_deg >= 0.0 && line_max_angle_deg < 90.0,
                "TrunkFitOptions", "line_max_angle_deg", "must be in [0, 90)");
  RequireOption(line_max_offset_px >= 0.0, "TrunkFitOptions",
                "line_max_offset_px", "must be >= 0");
  RequireOption(ransac_line_gate_px >= 0.0, "TrunkFitOptions",
                "ransac_line_gate_px", "must be >= 0");
  RequireOption(edge_margin_fraction >= 0.0 && edge_margin_fraction < 0.5,
                "TrunkFitOptions", "edge_margin_fraction",
                "must be in [0, 0.5)");
  RequireOption(min_points >= 9, "TrunkFitOptions", "min_points",
                "must be >= 9");
  RequireOption(max_num_iterations >= 1, "TrunkFitOptions",
                "max_num_iterations", "must be >= 1");
  ransac.Check();
  edges.Check();
}

void ExtractTrunkPoints(const TrunkFrameInput& input,
                        const TrunkFitOptions& options,
                        std::vector<Eigen::Vector3d>* points,
                        std::vector<Eigen::Vector2i>* pixels) {
  const cv::Mat& depth = input.depth_m;
  if (depth.empty()) throw std::invalid_argument("trunk frame: empty depth");
  if (depth.type() != CV_32F) {
    throw std::invalid_argument("trunk frame: depth is not CV_32F metres");
  }
  if (depth.cols != input.camera.width || depth.rows != input.camera.height) {
    throw std::invalid_argument(
        "trunk frame: depth size differs from the camera's");
  }
  CheckPolygon(input.polygon, depth.cols, depth.rows, "trunk polygon");
  for (const auto& n : input.neighbors) {
    CheckPolygon(n.polygon, n.camera.width, n.camera.height,
                 "neighbour trunk polygon");
  }
  points->clear();
  pixels->clear();
  const cv::Mat mask = TrunkPolygonMask(input.polygon, depth.size());
  for (int v = 0; v < depth.rows; ++v) {
    const uint8_t* m = mask.ptr<uint8_t>(v);
    const float* z = depth.ptr<float>(v);
    for (int u = 0; u < depth.cols; ++u) {
      if (!m[u]) continue;
      const double zu = z[u];
      if (!(zu >= options.min_depth_m && zu <= options.max_depth_m)) continue;
      const Eigen::Vector3d x =
          BackProjectDepthPixel(input.camera, Eigen::Vector2d(u, v), zu);
      bool keep = true;
      for (const auto& n : input.neighbors) {
        Eigen::Vector2d uv;
        if (!n.camera.ImageFromCamera(n.neighbor_from_frame * x, &uv) ||
            !InsidePolygon(n.polygon, uv)) {
          keep = false;
          break;
        }
      }
      if (!keep) continue;
      points->push_back(x);
      pixels->emplace_back(u, v);
    }
  }
}

std::vector<Eigen::Vector3d> EstimateDepthNormals(
    const cv::Mat& depth_m, const CameraIntrinsics& camera,
    const std::vector<Eigen::Vector2i>& pixels, int half_window_px,
    double max_jump_m) {
  std::vector<Eigen::Vector3d> normals(pixels.size(), Eigen::Vector3d::Zero());
  const int h = half_window_px;
  for (size_t k = 0; k < pixels.size(); ++k) {
    const int u0 = pixels[k].x(), v0 = pixels[k].y();
    const double z0 = depth_m.at<float>(v0, u0);
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Matrix3d second = Eigen::Matrix3d::Zero();
    int count = 0;
    for (int v = std::max(0, v0 - h); v <= std::min(depth_m.rows - 1, v0 + h);
         ++v) {
      for (int u = std::max(0, u0 - h); u <= std::min(depth_m.cols - 1, u0 + h);
           ++u) {
        const double z = depth_m.at<float>(v, u);
        if (!(z > 0.0) || std::abs(z - z0) > max_jump_m) continue;
        const Eigen::Vector3d x =
            BackProjectDepthPixel(camera, Eigen::Vector2d(u, v), z);
        sum += x;
        second += x * x.transpose();
        ++count;
      }
    }
    if (count < 6) continue;
    const Eigen::Vector3d mean = sum / count;
    const Eigen::Matrix3d cov = second / count - mean * mean.transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    // A degenerate (line-like) neighbourhood has two small eigenvalues.
    if (!(eig.eigenvalues()(1) > 4.0 * eig.eigenvalues()(0))) continue;
    Eigen::Vector3d n = eig.eigenvectors().col(0).normalized();
    if (n.dot(mean) > 0.0) n = -n;
    normals[k] = n;
  }
  return normals;
}

bool ProjectedCylinderBoundaries(const Cylinder& cylinder,
                                 Eigen::Vector3d* n_plus,
                                 Eigen::Vector3d* n_minus) {
  const Eigen::Vector3d a = cylinder.axis.normalized();
  const double r = cylinder.radius;
  double np[3], nm[3];
  if (!CylinderBoundaryPlanes(a.data(), cylinder.point.data(), r, np, nm)) {
    return false;
  }
  *n_plus = Eigen::Vector3d(np[0], np[1], np[2]);
  *n_minus = Eigen::Vector3d(nm[0], nm[1], nm[2]);
  return true;
}

Eigen::Vector3d InterpretationPlaneNormal(const CameraIntrinsics& camera,
                                          const Eigen::Vector2d& p1,
                                          const Eigen::Vector2d& p2,
                                          const Eigen::Vector2d& inside) {
  const Eigen::Vector2d x1 = camera.CameraFromImage(p1);
  const Eigen::Vector2d x2 = camera.CameraFromImage(p2);
  const Eigen::Vector2d xi = camera.CameraFromImage(inside);
  Eigen::Vector3d n = Eigen::Vector3d(x1.x(), x1.y(), 1.0)
                          .cross(Eigen::Vector3d(x2.x(), x2.y(), 1.0));
  n.normalize();
  if (n.dot(Eigen::Vector3d(xi.x(), xi.y(), 1.0)) < 0.0) n = -n;
  return n;
}

namespace {

// The two boundary lines of the trunk in the colour image (Canny + TLS in
// the polygon's silhouette band) with the polygon's and the lines' columns
// at mid-height, and their interpretation-plane normals n_a, n_b. False
// (status kNoEdges) when a line is missing.
bool DetectFrameLines(const TrunkFrameInput& input,
                      const std::vector<Eigen::Vector2i>& pixels,
                      const TrunkFitOptions& options, TrunkFitResult* out,
                      Eigen::Vector3d* n_a, Eigen::Vector3d* n_b) {
  TrunkFitResult& result = *out;
  result.lines =
      DetectTrunkBoundaryLines(input.color, input.polygon, options.edges);
  if (!result.lines.found()) {
    result.status = TrunkFitStatus::kNoEdges;
    result.message = std::string("no ") +
                     (result.lines.left.found ? "right" : "left") +
                     " trunk boundary line";
    return false;
  }
  {
    int vmin = pixels.front().y(), vmax = pixels.front().y();
    for (const auto& px : pixels) {
      vmin = std::min(vmin, px.y());
      vmax = std::max(vmax, px.y());
    }
    const int vm = (vmin + vmax) / 2;
    const cv::Mat mask =
        TrunkPolygonMask(input.polygon, input.depth_m.size());
    int xs = -1, xe = -1;
    for (int u = 0; u < mask.cols; ++u) {
      if (mask.at<uint8_t>(vm, u)) {
        if (xs < 0) xs = u;
        xe = u;
      }
    }
    result.polygon_left_px = xs;
    result.polygon_right_px = xe;
    auto x_at = [&](const Eigen::Vector3d& l) {
      return -(l(1) * vm + l(2)) / l(0);
    };
    result.line_left_px = x_at(result.lines.left.line);
    result.line_right_px = x_at(result.lines.right.line);
  }
  Eigen::Vector2d inside = Eigen::Vector2d::Zero();
  for (const auto& px : pixels) inside += px.cast<double>();
  inside /= static_cast<double>(pixels.size());
  *n_a = InterpretationPlaneNormal(input.camera, result.lines.left.top,
                                  result.lines.left.bottom, inside);
  *n_b = InterpretationPlaneNormal(input.camera, result.lines.right.top,
                                  result.lines.right.bottom, inside);
  return true;
}

// RANSAC on the trunk points (the two-oriented-point solver, the nine-point
// one when too few normals make it fail), hypotheses gated by the boundary
// lines when they are used. False (status kRansacFailed) without a cylinder
// of enough inliers.
bool FitTrunkRansac(const std::vector<Eigen::Vector3d>& points,
                    const std::vector<Eigen::Vector3d>& normals,
                    const TrunkFitOptions& options, double threshold,
                    double focal, const Eigen::Vector3d& n_a,
                    const Eigen::Vector3d& n_b, TrunkFitResult* out,
                    CylinderRansacResult* ransac_result) {
  TrunkFitResult& result = *out;
  CylinderRansacResult& rr = *ransac_result;
  CylinderRansacOptions ransac = options.ransac;
  ransac.inlier_threshold_m = threshold;
  CylinderHypothesisGate gate = nullptr;
  if (options.use_2d_constraints && options.ransac_line_gate_px > 0.0) {
    const double max_angle = options.ransac_line_gate_px / focal;
    gate = [&](const Cylinder& c) {
      Eigen::Vector3d np, nm;
      if (!ProjectedCylinderBoundaries(c, &np, &nm)) return false;
      double da, db;
      const int ia = ClosestBoundary(np, nm, n_a, &da);
      const int ib = ClosestBoundary(np, nm, n_b, &db);
      return ia != ib && da < max_angle && db < max_angle;
    };
  }
  const auto enough = [&](const CylinderRansacResult& r) {
    return r.success && r.num_inliers >= options.min_points / 2;
  };
  rr = RansacCylinder(points, normals, ransac, gate);
  result.ransac_iterations = rr.num_iterations;
  if (!enough(rr) && ransac.solver == CylinderSolver::kTwoOrientedPoints) {
    // Too few usable normals (a trunk a few pixels wide, or depth noise
    // comparable to the normal window: the local plane fits are rejected
    // as degenerate): sample nine points instead, normals only scoring.
    ransac.solver = CylinderSolver::kNinePoints;
    rr = RansacCylinder(points, normals, ransac, gate);
    result.ransac_iterations += rr.num_iterations;
    result.ransac_nine_point_fallback = true;
  }
  if (!enough(rr)) {
    result.status = TrunkFitStatus::kRansacFailed;
    result.message = rr.success ? "too few RANSAC inliers"
                                : "no admissible cylinder hypothesis";
    return false;
  }

  return true;
}

// Which observed lines agree (angle, offset) with the depth-only Eq. (4)
// fit of all trunk points started from the RANSAC cylinder: sets
// problem->use_a / use_b.
void GateLinesByDepthFit(const TrunkFrameInput& input,
                         const std::vector<Eigen::Vector3d>& points,
                         const TrunkFitOptions& options, double sigma_d,
                         const Cylinder& ransac_cylinder,
                         const TrunkFitResult& result,
                         const Eigen::Vector3d& n_a, const Eigen::Vector3d& n_b,
                         Eq4Problem* eq4) {
  Eq4Problem& problem = *eq4;
  // Depth-only reference for the line test (all trunk points).
  Eq4Problem depth = problem;
  depth.use_lines = false;
  depth.estimate_shift = false;
  depth.points = &points;
  depth.point_weight = 1.0 / sigma_d;
  Cylinder ref = ransac_cylinder;
  double s0 = 0.0, c0 = 0.0;
  int n0 = 0;
  bool ok = true;
  for (int round = 0; round < 2 && ok; ++round) {
    ok = SolveEq4(depth, &ref, &s0, &c0, &n0);
  }
  Eigen::Vector3d np, nm;
  if (ok && ProjectedCylinderBoundaries(ref, &np, &nm)) {
    const double cos_max =
        std::cos(options.line_max_angle_deg * M_PI / 180.0);
    auto agrees = [&](const TrunkBoundaryLine& seg,
                      const Eigen::Vector3d& n_obs) {
      double d;
      const Eigen::Vector3d l = PixelLineFromPlane(
          input.camera, ClosestBoundary(np, nm, n_obs, &d) == 0 ? np : nm);
      if (options.line_max_angle_deg > 0.0 &&
          std::abs(l.head<2>().dot(seg.line.head<2>())) < cos_max) {
        return false;
      }
      if (options.line_max_offset_px > 0.0) {
        const Eigen::Vector2d m = 0.5 * (seg.top + seg.bottom);
        const Eigen::Vector2d h =
            (seg.bottom - seg.top) / (2.0 * std::sqrt(3.0));
        for (const Eigen::Vector2d& q : {Eigen::Vector2d(m + h),
                                         Eigen::Vector2d(m - h)}) {
          if (std::abs(l(0) * q.x() + l(1) * q.y() + l(2)) >
              options.line_max_offset_px) {
            return false;
          }
        }
      }
      return true;
    };
    problem.use_a = agrees(result.lines.left, n_a);
    problem.use_b = agrees(result.lines.right, n_b);
  }
}

}  // namespace

TrunkFitResult FitTrunkFrame(const TrunkFrameInput& input,
                             const TrunkFitOptions& options) {
  options.Check();
  TrunkFitResult result;
  result.used_2d_constraints = options.use_2d_constraints;
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector2i> pixels;
  ExtractTrunkPoints(input, options, &points, &pixels);
  if (options.use_2d_constraints && input.color.empty()) {
    throw std::invalid_argument(
        "trunk frame: 2D constraints need the colour image");
  }
  result.num_points = static_cast<int>(points.size());
  if (result.num_points < options.min_points) {
    result.status = TrunkFitStatus::kTooFewPoints;
    result.message = std::to_string(result.num_points) +
                     " valid depth pixels in the polygon (need " +
                     std::to_string(options.min_points) + ")";
    return result;
  }
  std::vector<double> zs;
  zs.reserve(points.size());
  for (const auto& x : points) zs.push_back(x.z());
  std::nth_element(zs.begin(), zs.begin() + zs.size() / 2, zs.end());
  const double z_med = zs[zs.size() / 2];
  const double sigma_d = std::max(options.min_depth_sigma_m,
                                  options.depth_sigma_at_1m_m * z_med * z_med);
  result.depth_sigma_m = sigma_d;
  const double threshold = options.inlier_sigmas * sigma_d;
  const std::vector<Eigen::Vector3d> normals = EstimateDepthNormals(
      input.depth_m, input.camera, pixels, options.normal_half_window_px,
      options.normal_max_jump_sigmas * sigma_d);

  const double focal = input.camera.FocalX();
  Eigen::Vector3d n_a = Eigen::Vector3d::Zero(), n_b = Eigen::Vector3d::Zero();
  if (options.use_2d_constraints &&
      !DetectFrameLines(input, pixels, options, &result, &n_a, &n_b)) {
    return result;
  }
  CylinderRansacResult rr;
  if (!FitTrunkRansac(points, normals, options, threshold, focal, n_a, n_b,
                      &result, &rr)) {
    return result;
  }
  const CylinderRansacOptions& ransac = options.ransac;

  Eq4Problem problem;
  problem.points = &points;
  problem.point_weight = 1.0 / sigma_d;  // scaled below by sqrt(n_eff / N)
  problem.huber_m = 2.0 * sigma_d;
  problem.gate_m = 2.0 * threshold;
  problem.use_lines = options.use_2d_constraints;
  problem.n_a = n_a;
  problem.n_b = n_b;
  if (options.use_2d_constraints) {
    problem.a_start = input.camera.CameraFromImage(result.lines.left.top);
    problem.a_end = input.camera.CameraFromImage(result.lines.left.bottom);
    problem.b_start = input.camera.CameraFromImage(result.lines.right.top);
    problem.b_end = input.camera.CameraFromImage(result.lines.right.bottom);
  }
  problem.line_weight = 1.0 / (std::sqrt(2.0) * options.edge_sigma_px);
  problem.min_radius = ransac.min_radius_m;
  problem.max_radius = ransac.max_radius_m;
  problem.max_iterations = options.max_num_iterations;
  problem.estimate_shift =
      options.use_2d_constraints && options.estimate_registration_shift;
  problem.fx = focal;
  // With 2D constraints the flanks near the boundary lines are left out.
  std::vector<Eigen::Vector3d> refine_points;
  if (options.use_2d_constraints && options.edge_margin_fraction > 0.0) {
    const Eigen::Vector3d& la = result.lines.left.line;
    const Eigen::Vector3d& lb = result.lines.right.line;
    for (size_t i = 0; i < points.size(); ++i) {
      const Eigen::Vector3d h(pixels[i].x(), pixels[i].y(), 1.0);
      const double da = std::abs(la.dot(h)), db = std::abs(lb.dot(h));
      const double width = da + db;
      if (std::min(da, db) >= options.edge_margin_fraction * width) {
        refine_points.push_back(points[i]);
      }
    }
    problem.points = &refine_points;
  }
  problem.point_weight *= std::sqrt(
      options.depth_effective_samples /
      std::max<double>(1.0, static_cast<double>(problem.points->size())));
  Cylinder cyl = rr.cylinder;
  double shift_px = 0.0;
  if (options.use_2d_constraints) {
    GateLinesByDepthFit(input, points, options, sigma_d, rr.cylinder, result,
                        n_a, n_b, &problem);
  }
  result.left_line_used = options.use_2d_constraints && problem.use_a;
  result.right_line_used = options.use_2d_constraints && problem.use_b;
  // Two rounds: the second re-selects the points near the refined surface.
  for (int round = 0; round < 2; ++round) {
    if (!SolveEq4(problem, &cyl, &shift_px, &result.final_cost,
                  &result.num_refined_points)) {
      result.status = TrunkFitStatus::kRefineFailed;
      result.message = "Ceres refinement failed";
      result.cylinder = cyl;
      return result;
    }
  }
  result.registration_shift_px = shift_px;
  std::vector<Eigen::Vector3d> inliers;
  double sum2 = 0.0;
  for (const auto& x0 : points) {
    const Eigen::Vector3d x =
        x0 + Eigen::Vector3d::UnitX() * (shift_px * x0.z() / focal);
    const double e = cyl.SignedDistance(x);
    if (std::abs(e) < threshold) {
      inliers.push_back(x);
      sum2 += e * e;
    }
  }
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const auto& x : inliers) centroid += x;
  if (!inliers.empty()) {
    centroid /= static_cast<double>(inliers.size());
    cyl = CanonicalCylinder(cyl, centroid);
    result.rms_distance_m = std::sqrt(sum2 / inliers.size());
  }
  // The axis direction is a sign convention: point it up in the image
  // (towards -y), as a standing trunk's.
  if (cyl.axis.y() > 0.0) cyl.axis = -cyl.axis;
  result.cylinder = cyl;
  result.num_inliers = static_cast<int>(inliers.size());
  AxialExtent(cyl, inliers, &result.axial_min_m, &result.axial_max_m);
  if (options.use_2d_constraints) {
    Eigen::Vector3d np, nm;
    if (ProjectedCylinderBoundaries(cyl, &np, &nm)) {
      double d;
      const Eigen::Vector3d la = PixelLineFromPlane(
          input.camera, ClosestBoundary(np, nm, n_a, &d) == 0 ? np : nm);
      const Eigen::Vector3d lb = PixelLineFromPlane(
          input.camera, ClosestBoundary(np, nm, n_b, &d) == 0 ? np : nm);
      result.left_line_residual_px = SegmentToLinePx(la, result.lines.left);
      result.right_line_residual_px = SegmentToLinePx(lb, result.lines.right);
    }
  }
  const double eps = 1e-6;
  if (cyl.radius <= ransac.min_radius_m + eps ||
      cyl.radius >= ransac.max_radius_m - eps) {
    result.status = TrunkFitStatus::kRadiusOutOfRange;
    result.message = "refined radius at a limit";
    return result;
  }
  if (result.num_inliers < options.min_points / 2) {
    result.status = TrunkFitStatus::kRansacFailed;
    result.message = "too few inliers after refinement";
    return result;
  }
  result.status = TrunkFitStatus::kOk;
  return result;
}

}  // namespace treemorph
