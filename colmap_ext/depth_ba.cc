#include "colmap_ext/depth_ba.h"

#include <ceres/ceres.h>

#include <Eigen/SVD>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <stdexcept>

#include "colmap_ext/depth_ba_cost_functions.h"
#include "colmap_ext/pixel_convention.h"
#include "colmap_ext/row_dataset.h"
#include "colmap_ext/statistics.h"

namespace treemorph {

namespace {

struct ImageParams {
  double qvec[4];
  double tvec[3];
};

class ProgressCallback : public ceres::IterationCallback {
 public:
  ceres::CallbackReturnType operator()(
      const ceres::IterationSummary& s) override {
    std::cout << "  depth_ba iteration " << std::setw(3) << s.iteration
              << "  cost " << std::scientific << std::setprecision(6) << s.cost
              << "  step " << (s.step_is_successful ? "ok " : "rej") << "  "
              << std::fixed << std::setprecision(2)
              << s.cumulative_time_in_seconds << " s" << std::endl;
    return ceres::SOLVER_CONTINUE;
  }
};

}  // namespace

CameraIntrinsics IntrinsicsOf(const ModelCamera& camera) {
  CameraIntrinsics c;
  c.model = static_cast<CameraModelId>(camera.model_id);
  c.width = static_cast<int>(camera.width);
  c.height = static_cast<int>(camera.height);
  c.params = camera.params;
  return c;
}

DepthResidualModel MakeDepthResidualModel(const Rig& rig) {
  DepthResidualModel m;
  if (rig.has_ir) {
    m.ir = rig.ir;
    m.ir_from_color = rig.ir_from_color;
  } else if (rig.stereo_baseline_m && *rig.stereo_baseline_m > 0) {
    m.ir = rig.color;
    m.ir_from_color.translation =
        Eigen::Vector3d(-*rig.stereo_baseline_m, 0, 0);
  } else {
    m.kind = DepthResidualModel::kPoint3d;
    m.focal_px = rig.color.FocalX();
  }
  return m;
}

ceres::CostFunction* MakeDepthCost(const DepthResidualModel& m,
                                   const DepthObservation& o) {
  if (m.kind == DepthResidualModel::kIr) {
    return DepthIrCost::Create(m.ir, m.ir_from_color, o.x_color);
  }
  return DepthPointCost::Create(m.focal_px, o.x_color);
}

void DepthObservationOptions::Check() const {
  if (!(min_depth_m > 0)) {
    throw std::invalid_argument("min_depth_m must be positive");
  }
  if (!(max_depth_m > min_depth_m)) {
    throw std::invalid_argument("max_depth_m must exceed min_depth_m");
  }
  if (!(flying_pixel_rel_threshold > 0)) {
    throw std::invalid_argument("flying_pixel_rel_threshold must be positive");
  }
}

KeypointDepth SampleKeypointDepth(const cv::Mat& depth_m,
                                  const Eigen::Vector2d& uv_opencv,
                                  const DepthObservationOptions& options) {
  KeypointDepth out;
  const int u = static_cast<int>(std::lround(uv_opencv.x()));
  const int v = static_cast<int>(std::lround(uv_opencv.y()));
  if (depth_m.empty() || u < 1 || v < 1 || u >= depth_m.cols - 1 ||
      v >= depth_m.rows - 1) {
    return out;
  }
  const float z = depth_m.at<float>(v, u);
  if (!(z >= options.min_depth_m && z <= options.max_depth_m)) return out;
  float lo = z, hi = z;
  bool hole = false;
  for (int dv = -1; dv <= 1; ++dv) {
    for (int du = -1; du <= 1; ++du) {
      const float zn = depth_m.at<float>(v + dv, u + du);
      if (!(zn > 0)) hole = true;
      lo = std::min(lo, zn);
      hi = std::max(hi, zn);
    }
  }
  if (hole || hi - lo > options.flying_pixel_rel_threshold * z) {
    out.status = KeypointDepth::kFlying;
    return out;
  }
  out.status = KeypointDepth::kValid;
  out.depth_m = z;
  return out;
}

bool DepthAssociated(const Rig& rig, double z_model, double z_measured,
                     double gate_sigmas, double gate_min_m,
                     double sigma_disparity_px) {
  if (!(gate_sigmas > 0)) return true;
  const double f_ir = rig.has_ir ? rig.ir.FocalX() : rig.color.FocalX();
  const double sigma_z =
      rig.stereo_baseline_m && *rig.stereo_baseline_m > 0 && f_ir > 0
          ? z_measured * z_measured * sigma_disparity_px /
                (f_ir * *rig.stereo_baseline_m)
          : 0.01 * z_measured;
  return std::abs(z_model - z_measured) <=
         std::max(gate_sigmas * sigma_z, gate_min_m);
}

void DepthBundleAdjustmentOptions::Check() const {
  if (!(huber_reprojection_px > 0)) {
    throw std::invalid_argument("huber_reprojection_px must be positive");
  }
  if (!(huber_depth_px > 0)) {
    throw std::invalid_argument("huber_depth_px must be positive");
  }
  if (!(depth_gate_sigmas >= 0) || !(depth_gate_min_m >= 0) ||
      !(sigma_disparity_px > 0)) {
    throw std::invalid_argument(
        "depth_gate_sigmas and depth_gate_min_m must be >= 0, "
        "sigma_disparity_px > 0");
  }
  if (!(depth_weight >= 0)) {
    throw std::invalid_argument("depth_weight must be non-negative");
  }
  if (max_num_iterations < 0) {
    throw std::invalid_argument("max_num_iterations must be non-negative");
  }
  if (!(function_tolerance > 0)) {
    throw std::invalid_argument("function_tolerance must be positive");
  }
  if (num_threads < 1) {
    throw std::invalid_argument("num_threads must be at least 1");
  }
}

std::vector<DepthObservation> CollectDepthObservations(
    const Reconstruction& rec, const Rig& rig, const DepthProvider& depth,
    const DepthObservationOptions& options, DepthObservationStats* stats) {
  options.Check();
  DepthObservationStats local;
  std::vector<DepthObservation> out;
  for (size_t i = 0; i < rec.images.size(); ++i) {
    const ModelImage& image = rec.images[i];
    size_t with_point = 0;
    for (const auto& p : image.points2D) {
      with_point += p.point3D_id != kInvalidPoint3DId;
    }
    local.num_keypoints_with_point3D += with_point;
    const cv::Mat d = depth(image);
    if (d.empty()) {
      ++local.num_images_without_depth;
      local.num_invalid += with_point;
      continue;
    }
    for (size_t k = 0; k < image.points2D.size(); ++k) {
      const ModelPoint2D& p = image.points2D[k];
      if (p.point3D_id == kInvalidPoint3DId) continue;
      const Eigen::Vector2d uv = OpenCvFromColmapPixel(p.xy);
      const KeypointDepth kd = SampleKeypointDepth(d, uv, options);
      if (kd.status == KeypointDepth::kInvalid) {
        ++local.num_invalid;
        continue;
      }
      if (kd.status == KeypointDepth::kFlying) {
        ++local.num_flying;
        continue;
      }
      const float z = kd.depth_m;
      DepthObservation o;
      o.image_index = i;
      o.point2D_idx = static_cast<point2D_t>(k);
      o.point3D_id = p.point3D_id;
      o.uv_opencv = uv;
      o.depth_m = z;
      o.x_color = BackProjectDepthPixel(rig.color, uv, z);
      out.push_back(o);
    }
  }
  local.num_used = out.size();
  if (stats) *stats = local;
  return out;
}

MetricScaleReport EstimateMetricScale(
    const Reconstruction& rec, const std::vector<DepthObservation>& obs) {
  MetricScaleReport report;
  std::vector<double> ratios;
  std::vector<Eigen::Vector3d> model_cam, measured;
  for (const auto& o : obs) {
    const ModelPoint3D* p = rec.FindPoint3D(o.point3D_id);
    if (!p) continue;
    const Eigen::Vector3d x = rec.images[o.image_index].cam_from_world * p->xyz;
    if (!(x.z() > 0)) continue;
    ratios.push_back(o.x_color.z() / x.z());
    model_cam.push_back(x);
    measured.push_back(o.x_color);
  }
  report.num_observations = ratios.size();
  if (ratios.size() < 10) {
    throw std::runtime_error("metric scale: only " +
                             std::to_string(ratios.size()) +
                             " keypoints with valid depth (need at least 10)");
  }
  report.median_ratio = Median(ratios);

  // Robust refinement: x_measured = s * x_model in each camera frame,
  // minimised under a Huber loss by iteratively reweighted least squares.
  double s = report.median_ratio;
  std::vector<double> residuals(model_cam.size());
  for (int it = 0; it < 20; ++it) {
    for (size_t i = 0; i < model_cam.size(); ++i) {
      residuals[i] = (measured[i] - s * model_cam[i]).norm();
    }
    const double mad = Median(residuals);
    const double delta = std::max(1.5 * 1.4826 * mad, 1e-6);
    double num = 0, den = 0;
    for (size_t i = 0; i < model_cam.size(); ++i) {
      const double w = residuals[i] <= delta ? 1.0 : delta / residuals[i];
      num += w * measured[i].dot(model_cam[i]);
      den += w * model_cam[i].squaredNorm();
    }
    const double s_new = num / den;
    const bool done = std::abs(s_new - s) < 1e-12 * s;
    s = s_new;
    if (done) break;
  }
  double sum_sq = 0;
  size_t inliers = 0;
  for (size_t i = 0; i < model_cam.size(); ++i) {
    residuals[i] = (measured[i] - s * model_cam[i]).norm();
  }
  const double delta = std::max(3 * 1.4826 * Median(residuals), 1e-6);
  for (double r : residuals) {
    if (r <= delta) {
      sum_sq += r * r;
      ++inliers;
    }
  }
  report.world_metric_from_world_model.scale = s;
  report.alignment_rms_m = inliers ? std::sqrt(sum_sq / inliers) : 0;
  report.num_alignment_inliers = inliers;
  return report;
}

void ApplySimilarity(const Sim3d& new_from_old, Reconstruction* rec) {
  const Eigen::Quaterniond rs = new_from_old.rotation.normalized();
  for (auto& p : rec->points3D) p.xyz = new_from_old * p.xyz;
  for (auto& image : rec->images) {
    Rigid3d& pose = image.cam_from_world;
    const Eigen::Quaterniond r_new =
        (pose.rotation.normalized() * rs.conjugate()).normalized();
    pose.translation = new_from_old.scale * pose.translation -
                       (r_new * new_from_old.translation);
    pose.rotation = r_new;
  }
}

DepthBundleAdjustmentReport DepthBundleAdjust(
    const Rig& rig, const std::vector<DepthObservation>& obs,
    const DepthBundleAdjustmentOptions& options, Reconstruction* rec) {
  options.Check();
  const auto t0 = std::chrono::steady_clock::now();
  DepthBundleAdjustmentReport report;
  const DepthResidualModel depth_model = MakeDepthResidualModel(rig);
  report.depth_residual_kind = depth_model.KindName();

  std::vector<ImageParams> image_params(rec->images.size());
  for (size_t i = 0; i < rec->images.size(); ++i) {
    const Rigid3d& pose = rec->images[i].cam_from_world;
    QuaternionToColmap(pose.rotation.normalized(), image_params[i].qvec);
    for (int k = 0; k < 3; ++k) image_params[i].tvec[k] = pose.translation[k];
  }
  std::vector<Eigen::Vector3d> points(rec->points3D.size());
  std::unordered_map<point3D_t, size_t> point_index;
  for (size_t i = 0; i < rec->points3D.size(); ++i) {
    points[i] = rec->points3D[i].xyz;
    point_index[rec->points3D[i].point3D_id] = i;
  }

  struct Residual {
    ceres::CostFunction* cost;
    size_t image;
    size_t point;
    bool is_depth;
    double depth_m;  // measured (depth residuals only)
  };
  std::vector<Residual> residuals;
  for (size_t i = 0; i < rec->images.size(); ++i) {
    const ModelImage& image = rec->images[i];
    const ModelCamera* camera = rec->FindCamera(image.camera_id);
    if (!camera) {
      throw std::runtime_error("image " + image.name + " has no camera");
    }
    const CameraIntrinsics intrinsics = IntrinsicsOf(*camera);
    for (const auto& p : image.points2D) {
      if (p.point3D_id == kInvalidPoint3DId) continue;
      const auto it = point_index.find(p.point3D_id);
      if (it == point_index.end()) continue;
      residuals.push_back({ReprojectionCost::Create(intrinsics, p.xy), i,
                           it->second, false, 0});
    }
  }
  report.num_reprojection_residuals = residuals.size();
  if (options.use_depth) {
    for (const auto& o : obs) {
      const auto it = point_index.find(o.point3D_id);
      if (it == point_index.end() || o.image_index >= rec->images.size()) {
        continue;
      }
      const double z_model =
          (rec->images[o.image_index].cam_from_world * points[it->second]).z();
      if (!DepthAssociated(rig, z_model, o.depth_m, options.depth_gate_sigmas,
                           options.depth_gate_min_m,
                           options.sigma_disparity_px)) {
        ++report.num_depth_gated;
        continue;
      }
      residuals.push_back({MakeDepthCost(depth_model, o), o.image_index,
                           it->second, true, o.depth_m});
    }
  }
  report.num_depth_residuals =
      residuals.size() - report.num_reprojection_residuals;
  report.num_images = rec->images.size();
  report.num_points = rec->points3D.size();

  // RMS of each term (unweighted residual norms), before and after.
  auto rms = [&](double* reproj_px, double* depth_px, double* depth_m) {
    double s_o = 0, s_i = 0, s_m = 0;
    size_t n_o = 0, n_i = 0;
    for (const auto& r : residuals) {
      const double* params[3] = {image_params[r.image].qvec,
                                 image_params[r.image].tvec,
                                 points[r.point].data()};
      double res[3] = {0, 0, 0};
      r.cost->Evaluate(params, res, nullptr);
      const int n = r.cost->num_residuals();
      double sq = 0;
      for (int k = 0; k < n; ++k) sq += res[k] * res[k];
      if (r.is_depth) {
        s_i += sq;
        ++n_i;
        const Rigid3d pose(QuaternionFromColmap(image_params[r.image].qvec),
                           Eigen::Vector3d(image_params[r.image].tvec));
        const double z = (pose * points[r.point]).z();
        s_m += (z - r.depth_m) * (z - r.depth_m);
      } else {
        s_o += sq;
        ++n_o;
      }
    }
    *reproj_px = n_o ? std::sqrt(s_o / n_o) : 0;
    *depth_px = n_i ? std::sqrt(s_i / n_i) : 0;
    *depth_m = n_i ? std::sqrt(s_m / n_i) : 0;
  };
  rms(&report.rms_reprojection_px_initial, &report.rms_depth_px_initial,
      &report.rms_depth_m_initial);

  ceres::Problem::Options problem_options;
  problem_options.cost_function_ownership = ceres::TAKE_OWNERSHIP;
  problem_options.loss_function_ownership = ceres::TAKE_OWNERSHIP;
  problem_options.manifold_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  // Residuals hold their own cost functions; the problem takes them over.
  for (const auto& r : residuals) {
    ceres::LossFunction* loss =
        r.is_depth ? static_cast<ceres::LossFunction*>(new ceres::ScaledLoss(
                         new ceres::HuberLoss(options.huber_depth_px),
                         options.depth_weight * options.depth_weight,
                         ceres::TAKE_OWNERSHIP))
                   : new ceres::HuberLoss(options.huber_reprojection_px);
    problem.AddResidualBlock(r.cost, loss, image_params[r.image].qvec,
                             image_params[r.image].tvec,
                             points[r.point].data());
  }
  bool gauge_fixed = false;
  for (size_t i = 0; i < image_params.size(); ++i) {
    if (!problem.HasParameterBlock(image_params[i].qvec)) continue;
    problem.SetManifold(image_params[i].qvec, new ceres::QuaternionManifold);
    if (!gauge_fixed) {
      problem.SetParameterBlockConstant(image_params[i].qvec);
      problem.SetParameterBlockConstant(image_params[i].tvec);
      gauge_fixed = true;
    }
  }
  // Without depth the scale is free too: fix one more coordinate by
  // holding the second camera's translation (as COLMAP's BA does).
  if (report.num_depth_residuals == 0) {
    for (size_t i = 0, seen = 0; i < image_params.size(); ++i) {
      if (!problem.HasParameterBlock(image_params[i].tvec)) continue;
      if (++seen == 2) {
        problem.SetParameterBlockConstant(image_params[i].tvec);
        break;
      }
    }
  }

  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type =
      rec->images.size() <= 50 ? ceres::DENSE_SCHUR : ceres::SPARSE_SCHUR;
  solver_options.max_num_iterations = options.max_num_iterations;
  solver_options.function_tolerance = options.function_tolerance;
  solver_options.num_threads = options.num_threads;
  solver_options.minimizer_progress_to_stdout = false;
  ProgressCallback progress;
  if (options.print_progress) solver_options.callbacks.push_back(&progress);
  std::string why;
  if (!solver_options.IsValid(&why)) {
    solver_options.linear_solver_type = ceres::ITERATIVE_SCHUR;
    solver_options.preconditioner_type = ceres::SCHUR_JACOBI;
  }
  ceres::Solver::Summary summary;
  if (problem.NumResidualBlocks() > 0 && options.max_num_iterations > 0) {
    ceres::Solve(solver_options, &problem, &summary);
  }
  report.num_iterations = static_cast<int>(summary.iterations.size());
  report.converged = summary.termination_type == ceres::CONVERGENCE;
  report.termination = summary.message;

  rms(&report.rms_reprojection_px, &report.rms_depth_px, &report.rms_depth_m);
  // The problem owns and deletes the cost functions on destruction; compute
  // the RMS first (above), then write back.
  for (size_t i = 0; i < rec->images.size(); ++i) {
    rec->images[i].cam_from_world = Rigid3d(
        QuaternionFromColmap(image_params[i].qvec),
        Eigen::Vector3d(image_params[i].tvec[0], image_params[i].tvec[1],
                        image_params[i].tvec[2]));
  }
  for (size_t i = 0; i < rec->points3D.size(); ++i) {
    rec->points3D[i].xyz = points[i];
  }
  report.time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
          .count();
  return report;
}

std::string DepthBundleAdjustmentReport::ToString() const {
  std::ostringstream s;
  s << std::fixed << std::setprecision(4);
  s << "images: " << num_images << "\npoints: " << num_points
    << "\nreprojection residuals: " << num_reprojection_residuals
    << "\ndepth residuals used: " << num_depth_residuals << " ("
    << depth_residual_kind << ")"
    << "\ndepth observations rejected: " << num_depth_rejected
    << "\ndepth observations gated (not the point's surface): "
    << num_depth_gated
    << "\nRMS reprojection error (px): " << rms_reprojection_px_initial
    << " -> " << rms_reprojection_px
    << "\nRMS depth residual (IR px): " << rms_depth_px_initial << " -> "
    << rms_depth_px << "\nRMS depth error (m): " << rms_depth_m_initial
    << " -> " << rms_depth_m << "\niterations: " << num_iterations
    << (converged ? " (converged)" : " (not converged)")
    << "\ntime (s): " << time_s;
  return s.str();
}

}  // namespace treemorph
