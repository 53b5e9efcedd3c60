#include "merge/semantic_ba.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <numeric>
#include <set>
#include <sstream>
#include <stdexcept>
#include <unordered_map>

#include "colmap_ext/depth_ba_cost_functions.h"
#include "merge/semantic_ba_cost_functions.h"
#include "merge/semantic_transform.h"

namespace treemorph {

namespace {

struct ImageBlock {
  double q[4];
  double t[3];
};

struct SideParams {
  std::vector<ImageBlock> images;
  std::vector<std::array<double, 3>> points;
  std::unordered_map<point3D_t, size_t> point_index;
  std::unordered_map<std::string, size_t> image_by_name;
};

void LoadParams(const Reconstruction& rec, SideParams* p) {
  p->images.resize(rec.images.size());
  for (size_t i = 0; i < rec.images.size(); ++i) {
    const Eigen::Quaterniond q =
        rec.images[i].cam_from_world.rotation.normalized();
    QuaternionToColmap(q, p->images[i].q);
    for (int k = 0; k < 3; ++k) {
      p->images[i].t[k] = rec.images[i].cam_from_world.translation[k];
    }
    p->image_by_name[rec.images[i].name] = i;
  }
  p->points.resize(rec.points3D.size());
  for (size_t i = 0; i < rec.points3D.size(); ++i) {
    for (int k = 0; k < 3; ++k) p->points[i][k] = rec.points3D[i].xyz[k];
    p->point_index[rec.points3D[i].point3D_id] = i;
  }
}

// The pose an image block holds now.
Rigid3d CamFromWorld(const ImageBlock& ib) {
  return Rigid3d(QuaternionFromColmap(ib.q).normalized(),
                 Eigen::Vector3d(ib.t[0], ib.t[1], ib.t[2]));
}

void StoreParams(const SideParams& p, Reconstruction* rec) {
  for (size_t i = 0; i < rec->images.size(); ++i) {
    rec->images[i].cam_from_world = CamFromWorld(p.images[i]);
  }
  for (size_t i = 0; i < rec->points3D.size(); ++i) {
    rec->points3D[i].xyz =
        Eigen::Vector3d(p.points[i][0], p.points[i][1], p.points[i][2]);
  }
}

// A rotation whose first (cylinder) or third (plane) column is `axis`.
Eigen::Matrix3d FrameWithAxis(const Eigen::Vector3d& axis, int column) {
  const Eigen::Vector3d a = axis.normalized();
  const Eigen::Vector3d b = a.unitOrthogonal();
  const Eigen::Vector3d c = a.cross(b);
  Eigen::Matrix3d r;
  if (column == 0) {
    r << a, b, c;
  } else {
    r << b, c, a;  // b x c = a: right-handed with a as z
  }
  return r;
}

struct ObjectBlock {
  std::string tree_id, kind;
  double aa[3];
  double t[3];
  double shape = 0;  // r_s or t_s
  Rigid3d initial;
  std::vector<ceres::ResidualBlockId> residuals;
  size_t num_front = 0, num_back = 0;
};

void SetPose(const Rigid3d& object_from_world, ObjectBlock* o) {
  const Eigen::Matrix3d r = object_from_world.RotationMatrix();
  ceres::RotationMatrixToAngleAxis(r.data(), o->aa);
  for (int k = 0; k < 3; ++k) o->t[k] = object_from_world.translation[k];
  o->initial = object_from_world;
}

Rigid3d GetPose(const ObjectBlock& o) {
  Eigen::Matrix3d r;
  ceres::AngleAxisToRotationMatrix(o.aa, r.data());
  return Rigid3d(r, Eigen::Vector3d(o.t[0], o.t[1], o.t[2]));
}

// Mean over a side's images of the world correction new_world_from_cam *
// old_cam_from_world (the side's rigid motion in the solve).
Rigid3d MeanSideMotion(const SideParams& p, const Reconstruction& old_rec) {
  std::vector<Rigid3d> moves;
  for (size_t i = 0; i < old_rec.images.size(); ++i) {
    moves.push_back(CamFromWorld(p.images[i]).Inverse() *
                    old_rec.images[i].cam_from_world);
  }
  return AverageRigid(moves);
}

// world' = c * world for every camera and point of a side.
void MoveSide(const Rigid3d& c, SideParams* p) {
  const Rigid3d c_inv = c.Inverse();
  for (auto& ib : p->images) {
    const Rigid3d moved = CamFromWorld(ib) * c_inv;
    QuaternionToColmap(moved.rotation.normalized(), ib.q);
    for (int k = 0; k < 3; ++k) ib.t[k] = moved.translation[k];
  }
  for (auto& x : p->points) {
    const Eigen::Vector3d y = c * Eigen::Vector3d(x[0], x[1], x[2]);
    for (int k = 0; k < 3; ++k) x[k] = y[k];
  }
}

// keep_initial_tilt (semantic_ba.h, "The sides' relative tilt and
// height"): of the back side's mean rigid motion relative to the front's,
// the rotation about horizontal axes (swing-twist about the mean trunk axis,
// or the mean ground normal without trunks) is undone about the trunk
// objects' centre, then, if `undo_height`, the shift of that centre along
// the axis. Moves params[1] only.
struct TiltReset {
  double tilt_rad = 0, height_m = 0;
};

TiltReset UndoRelativeTilt(
    const std::vector<std::unique_ptr<ObjectBlock>>& objects,
    const Reconstruction& front_initial, const Reconstruction& back_initial,
    bool undo_height, SideParams params[2]) {
  TiltReset out;
  Eigen::Vector3d up = Eigen::Vector3d::Zero();
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  int n = 0;
  for (const bool trunks : {true, false}) {
    for (const auto& obj : objects) {
      if ((obj->kind == "trunk") != trunks) continue;
      const Rigid3d world_from_object = GetPose(*obj).Inverse();
      Eigen::Vector3d a =
          world_from_object.RotationMatrix().col(trunks ? 0 : 2);
      if (a.dot(up) < 0) a = -a;
      up += a;
      centre += world_from_object.translation;
      ++n;
    }
    if (n > 0) break;  // trunks if any, else grounds
  }
  if (n == 0 || up.norm() == 0) return out;
  up.normalize();
  centre /= n;
  const Eigen::Quaterniond relative =
      (MeanSideMotion(params[1], back_initial).rotation *
       MeanSideMotion(params[0], front_initial).rotation.inverse())
          .normalized();
  // relative = swing * twist, twist about `up`.
  const Eigen::Vector3d along = relative.vec().dot(up) * up;
  Eigen::Quaterniond twist(relative.w(), along.x(), along.y(), along.z());
  twist = twist.norm() < 1e-12 ? Eigen::Quaterniond::Identity()
                               : twist.normalized();
  const Eigen::Quaterniond swing = (relative * twist.inverse()).normalized();
  out.tilt_rad = Eigen::AngleAxisd(swing).angle();
  const Eigen::Matrix3d undo = swing.inverse().toRotationMatrix();
  MoveSide(Rigid3d(undo, centre - undo * centre), &params[1]);
  if (undo_height) {
    const Eigen::Vector3d shift =
        MeanSideMotion(params[1], back_initial) * centre -
        MeanSideMotion(params[0], front_initial) * centre;
    out.height_m = shift.dot(up);
    MoveSide(Rigid3d(Eigen::Matrix3d::Identity(), -out.height_m * up),
             &params[1]);
  }
  return out;
}

double Rms(ceres::Problem* problem,
           const std::vector<ceres::ResidualBlockId>& ids, double scale) {
  if (ids.empty()) return 0;
  ceres::Problem::EvaluateOptions eo;
  eo.residual_blocks = ids;
  eo.apply_loss_function = false;
  std::vector<double> r;
  problem->Evaluate(eo, nullptr, &r, nullptr, nullptr);
  if (r.empty()) return 0;
  double sq = 0;
  for (double v : r) sq += v * v;
  return std::sqrt(sq / r.size()) * scale;
}

// Ids of the residual blocks of one Ceres problem, by term.
struct Terms {
  std::vector<ceres::ResidualBlockId> reprojection, depth, semantic, axis,
      ground_offset;
};

double TermCost(const ceres::Problem& problem,
                const std::vector<ceres::ResidualBlockId>& ids) {
  double total = 0;
  for (const auto id : ids) {
    double c = 0;
    problem.EvaluateResidualBlock(id, true, &c, nullptr, nullptr);
    total += c;
  }
  return total;
}

// One line per iteration: total cost and the cost of each term (robustified,
// Ceres' 0.5 * sum rho), so that a stall can be attributed to a term. The
// Eq. (9) solve prints "semantic_ba: iteration N cost C (...)", the
// pre-alignment "semantic_ba: pre-alignment iteration N ...". With
// non-monotonic steps C is the cost of the current iterate and the terms
// are those of the best point so far (the parameters Ceres hands back).
class Progress : public ceres::IterationCallback {
 public:
  Progress(bool print, const std::string& stage, const ceres::Problem* problem,
           const Terms* terms)
      : print_(print), stage_(stage), problem_(problem), terms_(terms) {}
  ceres::CallbackReturnType operator()(
      const ceres::IterationSummary& s) override {
    if (print_) {
      std::cout << "semantic_ba: " << stage_ << "iteration " << s.iteration
                << " cost " << std::setprecision(10) << s.cost
                << std::setprecision(5) << " (reprojection "
                << TermCost(*problem_, terms_->reprojection) << ", depth "
                << TermCost(*problem_, terms_->depth) << ", semantic "
                << TermCost(*problem_, terms_->semantic);
      if (!terms_->axis.empty()) {
        std::cout << ", axis " << TermCost(*problem_, terms_->axis);
      }
      if (!terms_->ground_offset.empty()) {
        std::cout << ", ground heights "
                  << TermCost(*problem_, terms_->ground_offset);
      }
      std::cout << ") |step| " << std::setprecision(3) << s.step_norm
                << (s.step_is_successful ? "" : " (rejected)") << std::endl;
    }
    return ceres::SOLVER_CONTINUE;
  }

 private:
  bool print_;
  std::string stage_;
  const ceres::Problem* problem_;
  const Terms* terms_;
};

// The poses whose motion decides convergence (see "Stopping" in
// semantic_ba.h): every camera and object of a problem.
struct PoseSet {
  std::vector<const ImageBlock*> images;
  std::vector<const ObjectBlock*> objects;
};

// The Eq. (9) solve's own stopping rules (see "Stopping" in semantic_ba.h).
// (1) The lowest cost so far stalls (below). (2) No pose moves any more:
// after each successful iteration
// the motion of every pose of `poses` since the previous one, |change of
// its origin| + lever_m * |angle of its change of rotation| (the largest
// displacement of a point within lever_m of the origin); when it stays
// below tolerance_m in `window` successful iterations in a row, each taken
// with the trust region at its largest, the solve ends (Ceres:
// USER_SUCCESS). Rejected, invalid and non-monotonic steps (which have not
// moved the best point) are not counted. Needs
// update_state_every_iteration.
class StopMonitor : public ceres::IterationCallback {
 public:
  StopMonitor(const PoseSet& poses, double tolerance_m, double lever_m,
              int window, double max_radius, double function_tolerance,
              int best_window)
      : poses_(poses),
        tolerance_m_(tolerance_m),
        lever_m_(lever_m),
        window_(window),
        max_radius_(max_radius),
        function_tolerance_(function_tolerance),
        best_window_(best_window) {
    Snapshot(&previous_);
  }
  ceres::CallbackReturnType operator()(
      const ceres::IterationSummary& s) override {
    // The lowest cost so far, after each iteration: with non-monotonic steps
    // the iterate may wander above it and back without ever taking the
    // small step that Ceres' function tolerance waits for, so the solve
    // also ends when the lowest cost has not dropped by more than
    // function_tolerance of it in the last best_window iterations.
    best_.push_back(best_.empty() ? s.cost : std::min(best_.back(), s.cost));
    if (best_window_ > 0 && static_cast<int>(best_.size()) > best_window_) {
      const double before = best_[best_.size() - 1 - best_window_];
      if (before - best_.back() <= function_tolerance_ * best_.back()) {
        std::ostringstream m;
        m << "Best-cost tolerance reached: the lowest cost dropped by "
          << (before - best_.back()) / best_.back() << " of it in the last "
          << best_window_ << " iterations <= " << function_tolerance_ << ".";
        message_ = m.str();
        return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
      }
    }
    // The parameters seen here are the best point so far (Ceres copies the
    // point of lowest cost): a non-monotonic step that did not beat it moves
    // nothing yet.
    if (s.iteration == 0 || !s.step_is_successful || s.step_is_nonmonotonic) {
      return ceres::SOLVER_CONTINUE;
    }
    // Only steps at (nearly) the largest trust region count: a small step
    // after a few rejected ones (the damping still high) says nothing about
    // convergence.
    const bool undamped = s.trust_region_radius >= 0.5 * max_radius_;
    std::vector<Rigid3d> now;
    Snapshot(&now);
    double motion = 0;
    for (size_t i = 0; i < now.size(); ++i) {
      const double d_origin =
          (now[i].translation - previous_[i].translation).norm();
      const double angle =
          now[i].rotation.angularDistance(previous_[i].rotation);
      motion = std::max(motion, d_origin + lever_m_ * angle);
    }
    previous_ = std::move(now);
    last_motion_m_ = motion;
    still_ = motion < tolerance_m_ && undamped ? still_ + 1 : 0;
    if (tolerance_m_ > 0 && still_ >= window_) {
      std::ostringstream m;
      m << "Pose motion tolerance reached: no camera or object moved more "
           "than "
        << tolerance_m_ << " m (origin + " << lever_m_
        << " m x rotation angle) in each of the last " << window_
        << " successful iterations (last: " << motion << " m).";
      message_ = m.str();
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    return ceres::SOLVER_CONTINUE;
  }
  const std::string& message() const { return message_; }
  double last_motion_m() const { return last_motion_m_; }

 private:
  void Snapshot(std::vector<Rigid3d>* out) const {
    out->clear();
    for (const ImageBlock* ib : poses_.images) {
      out->push_back(CamFromWorld(*ib).Inverse());
    }
    for (const ObjectBlock* o : poses_.objects) {
      out->push_back(GetPose(*o).Inverse());
    }
  }
  const PoseSet& poses_;
  double tolerance_m_, lever_m_;
  int window_;
  double max_radius_;
  double function_tolerance_;
  int best_window_;
  std::vector<double> best_;
  std::vector<Rigid3d> previous_;
  int still_ = 0;
  double last_motion_m_ = 0;
  std::string message_;
};

void CheckPositive(double v, const char* name) {
  if (!(v > 0) || !std::isfinite(v)) {
    throw std::invalid_argument(
        std::string("SemanticBundleAdjustmentOptions.") + name +
        " must be positive");
  }
}

// An annotated depth point of a frame (camera coordinates) and the frame's
// pose block.
struct SemanticPoint {
  ImageBlock* image;
  Eigen::Vector3d x_cam;
  size_t frame_points;  // the frame's number of points of this object
};

// A point of a side's fitted trunk axis in the coordinates of an observing
// frame (at the frame's initial pose), standing for `weight` annotated
// points of that frame (pre-alignment only).
struct AxisPoint {
  ImageBlock* image;
  Eigen::Vector3d p_cam;
  double weight;
};

// The Ceres linear solver of a solve, by the name of
// SemanticBundleAdjustmentOptions::linear_solver.
void SetLinearSolver(const std::string& name, ceres::Solver::Options* so) {
  if (name == "dense_schur") {
    so->linear_solver_type = ceres::DENSE_SCHUR;
  } else if (name == "iterative_schur") {
    so->linear_solver_type = ceres::ITERATIVE_SCHUR;
    so->preconditioner_type = ceres::SCHUR_JACOBI;
  } else if (ceres::IsSparseLinearAlgebraLibraryTypeAvailable(
                 ceres::SUITE_SPARSE)) {  // "sparse_schur"
    so->linear_solver_type = ceres::SPARSE_SCHUR;
    so->sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  } else if (ceres::IsSparseLinearAlgebraLibraryTypeAvailable(
                 ceres::EIGEN_SPARSE)) {
    so->linear_solver_type = ceres::SPARSE_SCHUR;
    so->sparse_linear_algebra_library_type = ceres::EIGEN_SPARSE;
  } else {
    so->linear_solver_type = ceres::DENSE_SCHUR;
  }
}

// `poses`: the poses whose motion ends the solve (StopMonitor, with the
// best-cost rule when `nonmonotonic`), or null for Ceres' tolerances only.
SemanticBaSolveReport Solve(const SemanticBundleAdjustmentOptions& options,
                            int max_iterations, double function_tolerance,
                            bool nonmonotonic, const PoseSet* poses,
                            const std::string& stage, const Terms& terms,
                            ceres::Problem* problem, bool dense = false) {
  SemanticBaSolveReport out;
  out.max_num_iterations = max_iterations;
  if (problem->NumResidualBlocks() == 0 || max_iterations <= 0) {
    out.termination_type = "NOT_RUN";
    out.message = "no iterations run";
    return out;
  }
  const auto t0 = std::chrono::steady_clock::now();
  ceres::Solver::Options so;
  so.minimizer_type = ceres::TRUST_REGION;
  so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  SetLinearSolver(options.linear_solver, &so);
  // A few objects with the cameras held: small and dense.
  if (dense) so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = max_iterations;
  so.function_tolerance = function_tolerance;
  so.gradient_tolerance = options.gradient_tolerance;
  so.parameter_tolerance = options.parameter_tolerance;
  so.num_threads = options.num_threads;
  so.use_nonmonotonic_steps = nonmonotonic;
  so.max_trust_region_radius = options.max_trust_region_radius;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  // The per-term costs of the progress line and the pose motion are
  // evaluated at the parameters Ceres hands back after each iteration (the
  // best point so far).
  const bool monitor = poses && (options.pose_motion_tolerance_m > 0 ||
                                 (nonmonotonic && options.best_cost_window > 0));
  so.update_state_every_iteration = options.print_progress || monitor;
  Progress progress(options.print_progress, stage, problem, &terms);
  so.callbacks.push_back(&progress);
  std::unique_ptr<StopMonitor> stop;
  if (monitor) {
    stop = std::make_unique<StopMonitor>(
        *poses, options.pose_motion_tolerance_m, 1.0,
        options.pose_motion_window, options.max_trust_region_radius,
        function_tolerance, nonmonotonic ? options.best_cost_window : 0);
    so.callbacks.push_back(stop.get());
  }
  ceres::Solver::Summary summary;
  ceres::Solve(so, problem, &summary);
  for (const auto& it : summary.iterations) {
    out.costs.push_back(it.cost);
    if (it.iteration == 0) continue;
    if (!it.step_is_valid) {
      ++out.num_invalid_steps;
    } else if (!it.step_is_successful) {
      ++out.num_unsuccessful_steps;
    }
  }
  out.num_iterations = static_cast<int>(summary.iterations.size()) - 1;
  const bool stopped_by_monitor =
      stop && summary.termination_type == ceres::USER_SUCCESS &&
      !stop->message().empty();
  out.converged =
      summary.termination_type == ceres::CONVERGENCE || stopped_by_monitor;
  out.cap_reached = summary.termination_type == ceres::NO_CONVERGENCE &&
                    out.num_iterations >= max_iterations;
  out.termination_type =
      ceres::TerminationTypeToString(summary.termination_type);
  out.message = stopped_by_monitor ? stop->message() : summary.message;
  if (stop) out.last_pose_motion_m = stop->last_motion_m();
  out.initial_cost = summary.initial_cost;
  out.final_cost = summary.final_cost;
  out.linear_solver =
      ceres::LinearSolverTypeToString(summary.linear_solver_type_used);
  out.time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
          .count();
  return out;
}

}  // namespace

FrameCorrelation EstimateFrameCorrelation(
    const std::vector<FrameResiduals>& frames, double clip) {
  FrameCorrelation fc;
  std::vector<std::vector<double>> clipped(frames.size());
  std::unordered_map<size_t, std::pair<double, double>> cell_sum;  // sum, n
  for (size_t i = 0; i < frames.size(); ++i) {
    for (double v : frames[i].r) {
      clipped[i].push_back(std::clamp(v, -clip, clip));
      auto& c = cell_sum[frames[i].cell];
      c.first += clipped[i].back();
      c.second += 1;
    }
  }
  double ssw = 0, ssb = 0, n_total = 0, n_sq = 0;
  size_t df_w = 0, groups = 0;
  for (size_t i = 0; i < frames.size(); ++i) {
    const std::vector<double>& r = clipped[i];
    if (r.size() < 2) continue;
    const auto& c = cell_sum[frames[i].cell];
    const double cell_mean = c.first / c.second;
    const double n = static_cast<double>(r.size());
    double mean = 0;
    for (double v : r) mean += v - cell_mean;
    mean /= n;
    for (double v : r) {
      const double d = v - cell_mean - mean;
      ssw += d * d;
    }
    ssb += n * mean * mean;
    n_total += n;
    n_sq += n * n;
    df_w += r.size() - 1;
    ++groups;
  }
  fc.num_frames = groups;
  const size_t cells = cell_sum.size();
  if (groups < 2 || groups <= cells || df_w == 0) return fc;
  const double msw = ssw / static_cast<double>(df_w);
  const double msb = ssb / static_cast<double>(groups - cells);
  const double n0 =
      (n_total - n_sq / n_total) / static_cast<double>(groups - 1);
  const double sb2 = std::max(0.0, (msb - msw) / n0);
  fc.sigma_within_m = std::sqrt(msw);
  fc.sigma_between_m = std::sqrt(sb2);
  fc.rho = sb2 + msw > 0 ? sb2 / (sb2 + msw) : 0.0;
  return fc;
}

void SemanticBundleAdjustmentOptions::Check() const {
  CheckPositive(lambda_s, "lambda_s");
  CheckPositive(huber_reprojection_px, "huber_reprojection_px");
  CheckPositive(huber_depth_px, "huber_depth_px");
  CheckPositive(huber_semantic_m, "huber_semantic_m");
  CheckPositive(prealignment_huber_m, "prealignment_huber_m");
  if (!std::isfinite(tilt_free_play_m)) {
    throw std::invalid_argument(
        "SemanticBundleAdjustmentOptions.tilt_free_play_m must be finite");
  }
  CheckPositive(prealignment_function_tolerance,
                "prealignment_function_tolerance");
  CheckPositive(depth_weight, "depth_weight");
  if (!(depth_gate_sigmas >= 0) || !(depth_gate_min_m >= 0) ||
      !(sigma_disparity_px > 0)) {
    throw std::invalid_argument(
        "SemanticBundleAdjustmentOptions: depth_gate_sigmas and "
        "depth_gate_min_m must be >= 0, sigma_disparity_px > 0");
  }
  if (!(frame_point_correlation <= 1) ||
      !std::isfinite(frame_point_correlation)) {
    throw std::invalid_argument(
        "SemanticBundleAdjustmentOptions.frame_point_correlation must be at "
        "most 1 (negative: estimated)");
  }
  if (!(ground_height_weight >= 0)) {
    throw std::invalid_argument(
        "SemanticBundleAdjustmentOptions.ground_height_weight must be >= 0");
  }
  CheckPositive(function_tolerance, "function_tolerance");
  CheckPositive(gradient_tolerance, "gradient_tolerance");
  CheckPositive(parameter_tolerance, "parameter_tolerance");
  CheckPositive(max_trust_region_radius, "max_trust_region_radius");
  CheckPositive(default_measurement_height_m, "default_measurement_height_m");
  if (best_cost_window < 0) {
    throw std::invalid_argument(
        "SemanticBundleAdjustmentOptions.best_cost_window must be >= 0");
  }
  if (!(pose_motion_tolerance_m >= 0) || pose_motion_window < 1) {
    throw std::invalid_argument(
        "SemanticBundleAdjustmentOptions.pose_motion_tolerance_m must be >= 0 "
        "and pose_motion_window at least 1");
  }
  if (max_points_per_observation < 1) {
    throw std::invalid_argument(
        "SemanticBundleAdjustmentOptions.max_points_per_observation must be at "
        "least 1");
  }
  if (max_num_iterations < 0) {
    throw std::invalid_argument(
        "SemanticBundleAdjustmentOptions.max_num_iterations must be >= 0");
  }
  if (prealignment_max_num_iterations < 0) {
    throw std::invalid_argument(
        "SemanticBundleAdjustmentOptions.prealignment_max_num_iterations must "
        "be >= 0");
  }
  if (num_threads < 1) {
    throw std::invalid_argument(
        "SemanticBundleAdjustmentOptions.num_threads must be at least 1");
  }
  if (linear_solver != "sparse_schur" && linear_solver != "iterative_schur" &&
      linear_solver != "dense_schur") {
    throw std::invalid_argument(
        "SemanticBundleAdjustmentOptions.linear_solver must be sparse_schur, "
        "iterative_schur or dense_schur, not \"" + linear_solver + "\"");
  }
}

namespace {

// The problem of Eq. (9) and its parts, as COLMAP's BundleAdjuster: the
// sides' parameter blocks, the depth association gate, the semantic
// objects with their annotated points, and the functions that add each
// kind of term, parameterize and fix the gauge. SemanticBundleAdjust builds
// the Eq. (9) problem, the pre-alignment's and the tilt reset's object fit
// from it.
struct SemanticProblem {
  SemanticProblem(const Rig& rig_in, const SemanticBundleAdjustmentInput& in,
                  const SemanticBundleAdjustmentOptions& opts,
                  const Reconstruction* front, const Reconstruction* back,
                  const SideSemantics* front_sem, const SideSemantics* back_sem,
                  SemanticBundleAdjustmentReport* rep)
      : rig(rig_in),
        options(opts),
        report(*rep),
        depth_model(MakeDepthResidualModel(rig_in)),
        excluded(in.excluded.begin(), in.excluded.end()),
        sqrt_lambda(std::sqrt(opts.lambda_s)) {
    recs[0] = front;
    recs[1] = back;
    depth[0] = &in.front_depth;
    depth[1] = &in.back_depth;
    sems[0] = front_sem;
    sems[1] = back_sem;
    for (int s = 0; s < 2; ++s) LoadParams(*recs[s], &params[s]);
    report.depth_residual_kind = depth_model.KindName();
  }

  // The association gate of Eq. (2)'s E_i (DepthAssociated), decided once
  // on the initial models: without it the other-surface observations that
  // depth_ba left out (2 % of them, at silhouettes) came back here, and the
  // solve bent each side towards them.
  void GateDepthObservations() {
  for (int s = 0; s < 2 && options.use_depth; ++s) {
    const Reconstruction& rec = *recs[s];
    depth_used[s].assign(depth[s]->size(), 0);
    for (size_t j = 0; j < depth[s]->size(); ++j) {
      const DepthObservation& o = (*depth[s])[j];
      if (o.image_index >= rec.images.size()) continue;
      const auto it = params[s].point_index.find(o.point3D_id);
      if (it == params[s].point_index.end()) continue;
      const std::array<double, 3>& x = params[s].points[it->second];
      const double z_model =
          (rec.images[o.image_index].cam_from_world *
           Eigen::Vector3d(x[0], x[1], x[2]))
              .z();
      if (DepthAssociated(rig, z_model, o.depth_m, options.depth_gate_sigmas,
                          options.depth_gate_min_m,
                          options.sigma_disparity_px)) {
        depth_used[s][j] = 1;
      } else {
        ++report.num_depth_gated;
      }
    }
  }
  }

  // Eq. (2) for both sides, into `problem`.
  void AddSingleSideTerms(ceres::Problem* problem, Terms* terms) {
    for (int s = 0; s < 2; ++s) {
      const Reconstruction& rec = *recs[s];
      SideParams& p = params[s];
      for (size_t i = 0; i < rec.images.size(); ++i) {
        const ModelImage& im = rec.images[i];
        const ModelCamera* cam = rec.FindCamera(im.camera_id);
        if (!cam) continue;
        const CameraIntrinsics intr = IntrinsicsOf(*cam);
        for (const auto& p2 : im.points2D) {
          if (p2.point3D_id == kInvalidPoint3DId) continue;
          auto it = p.point_index.find(p2.point3D_id);
          if (it == p.point_index.end()) continue;
          terms->reprojection.push_back(problem->AddResidualBlock(
              ReprojectionCost::Create(intr, p2.xy),
              new ceres::HuberLoss(options.huber_reprojection_px),
              p.images[i].q, p.images[i].t, p.points[it->second].data()));
        }
      }
      if (!options.use_depth) continue;
      for (size_t j = 0; j < depth[s]->size(); ++j) {
        if (!depth_used[s][j]) continue;
        const DepthObservation& o = (*depth[s])[j];
        auto it = p.point_index.find(o.point3D_id);
        if (it == p.point_index.end()) continue;
        ceres::CostFunction* cost = MakeDepthCost(depth_model, o);
        ceres::LossFunction* loss =
            new ceres::HuberLoss(options.huber_depth_px);
        if (options.depth_weight != 1.0) {
          loss = new ceres::ScaledLoss(
              loss, options.depth_weight * options.depth_weight,
              ceres::TAKE_OWNERSHIP);
        }
        terms->depth.push_back(problem->AddResidualBlock(
            cost, loss, p.images[o.image_index].q, p.images[o.image_index].t,
            p.points[it->second].data()));
      }
    }
  }

  // The semantic objects shared by both sides (trunks, then grounds), each
  // started at the mean of the two sides' fits, with their annotated points.
  void SetUpObjects() {
  if (options.use_semantics) {
    for (const auto& tf : sems[0]->trunks) {
      if (!options.use_trunks) break;
      if (tf.status != "ok") continue;
      const TrunkObject* tb = sems[1]->FindTrunk(tf.tree_id);
      if (!tb || tb->status != "ok" || excluded.count("trunk:" + tf.tree_id)) {
        continue;
      }
      auto obj = std::make_unique<ObjectBlock>();
      obj->tree_id = tf.tree_id;
      obj->kind = "trunk";
      obj->shape = 0.5 * (tf.cylinder.radius + tb->cylinder.radius);
      const Eigen::Vector3d af = tf.cylinder.axis.normalized();
      Eigen::Vector3d ab = tb->cylinder.axis.normalized();
      if (af.dot(ab) < 0) ab = -ab;
      const Eigen::Vector3d a = (af + ab).normalized();
      const Eigen::Vector3d pf = tf.cylinder.point;
      const Eigen::Vector3d pb =
          tb->cylinder.point + (pf - tb->cylinder.point).dot(ab) * ab;
      const Eigen::Vector3d c = 0.5 * (pf + pb);
      const Eigen::Matrix3d world_r_object = FrameWithAxis(a, 0);
      SetPose(Rigid3d(world_r_object, c).Inverse(), obj.get());
      const std::vector<ObjectObservation>* obs[2] = {&tf.observations,
                                                      &tb->observations};
      const Cylinder* cyl[2] = {&tf.cylinder, &tb->cylinder};
      CollectPoints(obj.get(), obs, cyl);
      objects.push_back(std::move(obj));
    }
    for (const auto& gf : sems[0]->grounds) {
      if (!options.use_grounds) break;
      if (gf.status != "ok") continue;
      const GroundObject* gb = sems[1]->FindGround(gf.tree_id);
      if (!gb || gb->status != "ok" || excluded.count("ground:" + gf.tree_id)) {
        continue;
      }
      auto obj = std::make_unique<ObjectBlock>();
      obj->tree_id = gf.tree_id;
      obj->kind = "ground";
      obj->shape = 0.5 * (gf.t_s + gb->t_s);
      const Eigen::Vector3d nf = gf.plane.normal.normalized();
      Eigen::Vector3d nb = gb->plane.normal.normalized();
      if (nf.dot(nb) < 0) nb = -nb;
      const Eigen::Vector3d n = (nf + nb).normalized();
      const Eigen::Vector3d pf = gf.plane.point;
      const Eigen::Vector3d pb = pf + (gb->plane.point - pf).dot(nb) * nb;
      const Eigen::Vector3d c = 0.5 * (pf + pb);
      SetPose(Rigid3d(FrameWithAxis(n, 2), c).Inverse(), obj.get());
      const std::vector<ObjectObservation>* obs[2] = {&gf.observations,
                                                      &gb->observations};
      const Cylinder* none[2] = {nullptr, nullptr};
      CollectPoints(obj.get(), obs, none);
      objects.push_back(std::move(obj));
    }
  }
    report.num_objects = objects.size();
  }

  // One object's annotated points of both sides. `cylinders`: the two
  // sides' fitted trunks (front frame), for the axis points of the
  // pre-alignment; null for a ground.
  void CollectPoints(ObjectBlock* obj,
                     const std::vector<ObjectObservation>* side_obs[2],
                     const Cylinder* cylinders[2]) {
    std::vector<SemanticPoint> pts;
    std::vector<AxisPoint> axis_pts, centroids;
    for (int s = 0; s < 2; ++s) {
      for (const auto& ob : *side_obs[s]) {
        auto it = params[s].image_by_name.find(ob.image_name);
        if (it == params[s].image_by_name.end()) {
          ++missing_images;
          continue;
        }
        ImageBlock* ib = &params[s].images[it->second];
        const size_t n = ob.points_in_camera.size();
        const size_t m =
            std::min<size_t>(n, options.max_points_per_observation);
        if (m == 0) continue;
        double h_min = std::numeric_limits<double>::infinity();
        double h_max = -h_min;
        const Rigid3d& cam_from_world =
            recs[s]->images[it->second].cam_from_world;
        const Rigid3d world_from_cam = cam_from_world.Inverse();
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        const Eigen::Vector3d a =
            cylinders[s] ? cylinders[s]->axis.normalized()
                         : Eigen::Vector3d::Zero();
        FrameResiduals fr{2 * objects.size() + s, {}};
        for (size_t k = 0; k < m; ++k) {
          const Eigen::Vector3d& x = ob.points_in_camera[k * n / m];
          sum += x;
          pts.push_back({ib, x, m});
          (s == 0 ? obj->num_front : obj->num_back)++;
          if (cylinders[s]) {
            const Eigen::Vector3d d = world_from_cam * x - cylinders[s]->point;
            const double h = d.dot(a);
            h_min = std::min(h_min, h);
            h_max = std::max(h_max, h);
            fr.r.push_back((d - h * a).norm() - cylinders[s]->radius);
          }
        }
        if (!cylinders[s]) {  // a ground: the frame's centroid
          centroids.push_back({ib, sum / static_cast<double>(m),
                               static_cast<double>(m)});
        } else {
          frame_residuals.push_back(std::move(fr));
          // The frame's annotated points, summarised by the segment of the
          // side's axis they span (two ends, m/2 points each).
          for (const double h : {h_min, h_max}) {
            axis_pts.push_back({ib,
                                cam_from_world * (cylinders[s]->point + h * a),
                                0.5 * static_cast<double>(m)});
          }
        }
      }
    }
    object_points.push_back(std::move(pts));
    object_axis_points.push_back(std::move(axis_pts));
    object_centroids.push_back(std::move(centroids));
  }

  // Each frame's points weighed as its effective number of independent
  // points (see "Correlated points of a frame" in semantic_ba.h).
  void EstimateFrameWeights() {
    const FrameCorrelation fc =
        EstimateFrameCorrelation(frame_residuals, options.huber_semantic_m);
    report.frame_sigma_within_m = fc.sigma_within_m;
    report.frame_sigma_between_m = fc.sigma_between_m;
    report.frame_correlation_estimated = fc.rho;
    report.frame_correlation =
        options.frame_point_correlation < 0 ? fc.rho
                                            : options.frame_point_correlation;
    rho = report.frame_correlation;
  }
  double FrameWeight(double m) const { return 1.0 / (1.0 + (m - 1.0) * rho); }

  // The ground slabs' free play at the initial poses: t_s less the largest
  // distance of the object's points from its mid-plane, median over the
  // ground objects (see "The sides' relative tilt and height").
  void MeasureSlabFreePlay() {
    std::vector<double> play;
    for (size_t i = 0; i < objects.size(); ++i) {
      if (objects[i]->kind != "ground" || object_points[i].empty()) continue;
      double spread = 0;
      for (const auto& sp : object_points[i]) {
        const Eigen::Vector3d x_world =
            CamFromWorld(*sp.image).Inverse() * sp.x_cam;
        const Eigen::Vector3d x = objects[i]->initial * x_world;
        spread = std::max(spread, std::abs(x.z()));
      }
      play.push_back(objects[i]->shape - spread);
    }
    if (!play.empty()) {
      std::nth_element(play.begin(), play.begin() + play.size() / 2,
                       play.end());
      report.slab_free_play_m = play[play.size() / 2];
    }
  }

  // The semantic terms into `problem`: phi_0 for grounds; phi_1 for trunks
  // (Eq. (9)), or the axis terms of the pre-alignment when `axis_stage`.
  // `record`: the object's residual ids are kept for its report (the
  // problem of Eq. (9) only).
  void AddSemanticTerms(ceres::Problem* problem, bool axis_stage, bool record,
                        Terms* terms) {
    for (size_t i = 0; i < objects.size(); ++i) {
      ObjectBlock* obj = objects[i].get();
      const bool trunk = obj->kind == "trunk";
      if (axis_stage && trunk) {
        for (const auto& ap : object_axis_points[i]) {
          const double lambda = options.lambda_s * ap.weight;
          terms->axis.push_back(problem->AddResidualBlock(
              SemanticAxisCost::Create(ap.p_cam, lambda),
              new ceres::HuberLoss(std::sqrt(lambda) *
                                   options.prealignment_huber_m),
              ap.image->q, ap.image->t, obj->aa, obj->t));
        }
        continue;
      }
      if (!trunk && options.ground_height_weight > 0) {
        for (const auto& gc : object_centroids[i]) {
          const double lambda =
              options.lambda_s * options.ground_height_weight * gc.weight *
              FrameWeight(gc.weight);
          const ceres::ResidualBlockId id = problem->AddResidualBlock(
              // The frame's mean signed distance from the mid-plane:
              // phi_0 of its centroid with a slab of zero thickness (the
              // transform is affine; the sign of phi does not enter the
              // squared cost).
              SemanticPlaneCost::Create(gc.p_cam, 0.0, lambda),
              new ceres::HuberLoss(std::sqrt(lambda) * options.huber_semantic_m),
              gc.image->q, gc.image->t, obj->aa, obj->t);
          terms->ground_offset.push_back(id);
        }
      }
      for (const auto& sp : object_points[i]) {
        ceres::CostFunction* cost =
            trunk ? SemanticCylinderCost::Create(sp.x_cam, obj->shape,
                                                 options.lambda_s)
                  : SemanticPlaneCost::Create(sp.x_cam, obj->shape,
                                              options.lambda_s);
        ceres::LossFunction* loss =
            new ceres::HuberLoss(sqrt_lambda * options.huber_semantic_m);
        const double w = FrameWeight(static_cast<double>(sp.frame_points));
        if (w != 1.0) {
          loss = new ceres::ScaledLoss(loss, w, ceres::TAKE_OWNERSHIP);
        }
        const ceres::ResidualBlockId id = problem->AddResidualBlock(
            cost, loss, sp.image->q, sp.image->t, obj->aa, obj->t);
        if (record) obj->residuals.push_back(id);
        terms->semantic.push_back(id);
      }
    }
  }

  // The object poses' own gauge (about and along a trunk's axis, about a
  // slab's normal and in its plane) left out of the solve
  // (NewObjectRotationManifold; "Object gauge" in semantic_ba.h).
  void SetObjectManifolds(ceres::Problem* problem) {
    if (!options.fix_object_gauge) return;
    for (const auto& obj : objects) {
      const bool cylinder = obj->kind == "trunk";
      if (problem->HasParameterBlock(obj->aa)) {
        problem->SetManifold(obj->aa, NewObjectRotationManifold(cylinder));
      }
      if (problem->HasParameterBlock(obj->t)) {
        problem->SetManifold(obj->t, NewObjectTranslationManifold(cylinder));
      }
    }
  }

  // Manifolds and gauge: the pose of the first front image (name order) with
  // a residual is held constant.
  void SetManifoldsAndGauge(ceres::Problem* problem) {
    SetObjectManifolds(problem);
    for (int s = 0; s < 2; ++s) {
      for (auto& ib : params[s].images) {
        if (problem->HasParameterBlock(ib.q)) {
          problem->SetManifold(ib.q, new ceres::QuaternionManifold());
        }
      }
    }
    for (int s = 0; s < 2; ++s) {
      std::vector<size_t> order(recs[s]->images.size());
      std::iota(order.begin(), order.end(), 0);
      std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
        return recs[s]->images[a].name < recs[s]->images[b].name;
      });
      for (size_t i : order) {
        ImageBlock& ib = params[s].images[i];
        if (problem->HasParameterBlock(ib.q) &&
            problem->HasParameterBlock(ib.t)) {
          problem->SetParameterBlockConstant(ib.q);
          problem->SetParameterBlockConstant(ib.t);
          return;
        }
      }
    }
  }

  const Rig& rig;
  const SemanticBundleAdjustmentOptions& options;
  SemanticBundleAdjustmentReport& report;
  const Reconstruction* recs[2];
  const std::vector<DepthObservation>* depth[2];
  const SideSemantics* sems[2];
  SideParams params[2];
  const DepthResidualModel depth_model;
  std::vector<char> depth_used[2];
  const std::set<std::string> excluded;
  std::vector<std::unique_ptr<ObjectBlock>> objects;
  std::vector<std::vector<SemanticPoint>> object_points;
  std::vector<std::vector<AxisPoint>> object_axis_points;
  // Per ground object: each frame's centroid of its subsampled points.
  std::vector<std::vector<AxisPoint>> object_centroids;
  std::vector<FrameResiduals> frame_residuals;  // trunks only
  size_t missing_images = 0;
  const double sqrt_lambda;
  double rho = 0.0;
};

}  // namespace

SemanticBundleAdjustmentResult SemanticBundleAdjust(
    const Rig& rig, const SemanticBundleAdjustmentInput& input,
    const SemanticBundleAdjustmentOptions& options) {
  options.Check();
  const auto t_start = std::chrono::steady_clock::now();
  SemanticBundleAdjustmentResult result;
  SemanticBundleAdjustmentReport& report = result.report;

  // The back side in the front frame.
  Reconstruction back_initial = input.back;
  TransformReconstruction(input.front_from_back, &back_initial);
  back_initial.Reindex();
  Reconstruction front_initial = input.front;
  front_initial.Reindex();
  result.front_semantics_initial = input.front_semantics;
  result.back_semantics_initial = input.back_semantics;
  TransformSideSemantics(input.front_from_back, &result.back_semantics_initial);
  result.alignment_initial = ComputeRowAlignment(
      result.front_semantics_initial, result.back_semantics_initial,
      options.default_measurement_height_m);

  SemanticProblem sp(rig, input, options, &front_initial, &back_initial,
                     &result.front_semantics_initial,
                     &result.back_semantics_initial, &report);
  if (options.use_depth) sp.GateDepthObservations();
  if (options.use_semantics) sp.SetUpObjects();
  report.num_objects = sp.objects.size();
  sp.EstimateFrameWeights();
  sp.MeasureSlabFreePlay();
  const std::vector<std::unique_ptr<ObjectBlock>>& objects = sp.objects;
  SideParams* params = sp.params;
  const double sqrt_lambda = sp.sqrt_lambda;

  ceres::Problem::Options po;
  po.loss_function_ownership = ceres::TAKE_OWNERSHIP;

  // The problem of Eq. (9).
  ceres::Problem problem(po);
  Terms terms;
  sp.AddSingleSideTerms(&problem, &terms);
  sp.AddSemanticTerms(&problem, false, true, &terms);
  sp.SetManifoldsAndGauge(&problem);
  report.num_reprojection_residuals = terms.reprojection.size();
  report.num_depth_residuals = terms.depth.size();
  report.num_semantic_residuals = terms.semantic.size();
  report.num_images = front_initial.images.size() + back_initial.images.size();
  report.num_points =
      front_initial.points3D.size() + back_initial.points3D.size();

  report.rms_reprojection_px_initial = Rms(&problem, terms.reprojection, 1.0);
  report.rms_depth_px_initial = Rms(&problem, terms.depth, 1.0);
  report.rms_semantic_m_initial =
      Rms(&problem, terms.semantic, 1.0 / sqrt_lambda);
  std::vector<double> obj_rms_initial;
  for (const auto& o : objects) {
    obj_rms_initial.push_back(Rms(&problem, o->residuals, 1.0 / sqrt_lambda));
  }

  // Pre-alignment (an optimisation strategy, see semantic_ba.h): the same
  // problem with every trunk's phi_1 terms replaced by the axis terms.
  bool any_trunk = false;
  for (const auto& o : objects) any_trunk = any_trunk || o->kind == "trunk";
  if (options.prealignment && any_trunk &&
      options.prealignment_max_num_iterations > 0 &&
      options.max_num_iterations > 0) {
    ceres::Problem pre(po);
    Terms pre_terms;
    sp.AddSingleSideTerms(&pre, &pre_terms);
    sp.AddSemanticTerms(&pre, true, false, &pre_terms);
    sp.SetManifoldsAndGauge(&pre);
    report.num_axis_residuals = pre_terms.axis.size();
    report.prealignment_solve =
        Solve(options, options.prealignment_max_num_iterations,
              options.prealignment_function_tolerance,
              /*nonmonotonic=*/false, nullptr, "pre-alignment ", pre_terms,
              &pre);
    const SemanticBaSolveReport& o = report.prealignment_solve;
    report.prealignment_iteration_costs = o.costs;
    report.prealignment_num_iterations = o.num_iterations;
    report.prealignment_termination = o.message;
  }

  PoseSet poses;
  for (int s = 0; s < 2; ++s) {
    for (const auto& ib : params[s].images) {
      if (problem.HasParameterBlock(ib.q)) poses.images.push_back(&ib);
    }
  }
  for (const auto& obj : objects) poses.objects.push_back(obj.get());
  report.solve = Solve(options, options.max_num_iterations,
                       options.function_tolerance, options.nonmonotonic_steps,
                       &poses, "", terms, &problem);
  const SemanticBaSolveReport& o = report.solve;
  report.iteration_costs = o.costs;
  report.num_iterations = o.num_iterations;
  report.converged = o.converged;
  report.termination = o.message;

  // Keep the initial tilt and height where the slabs leave them free
  // (UndoRelativeTilt; the height is observed with the ground-height
  // terms). The rotation about the vertical, the horizontal shifts and the
  // per-frame corrections of the solve are kept; the objects are then
  // refitted to their points.
  if (options.keep_initial_tilt && !objects.empty() && o.num_iterations > 0 &&
      report.slab_free_play_m >= options.tilt_free_play_m) {
    const TiltReset undone =
        UndoRelativeTilt(objects, front_initial, back_initial,
                         /*undo_height=*/options.ground_height_weight == 0,
                         params);
    report.tilt_reset_rad = undone.tilt_rad;
    report.height_reset_m = undone.height_m;
    // The objects refitted to their points, every camera held.
    ceres::Problem fit(po);
    Terms fit_terms;
    sp.AddSemanticTerms(&fit, false, false, &fit_terms);
    sp.SetObjectManifolds(&fit);
    for (int s = 0; s < 2; ++s) {
      for (auto& ib : params[s].images) {
        if (fit.HasParameterBlock(ib.q)) fit.SetParameterBlockConstant(ib.q);
        if (fit.HasParameterBlock(ib.t)) fit.SetParameterBlockConstant(ib.t);
      }
    }
    report.tilt_reset_fit_solve =
        Solve(options, options.max_num_iterations, options.function_tolerance,
              /*nonmonotonic=*/false, nullptr, "tilt reset: object fit ",
              fit_terms, &fit, /*dense=*/true);
  }

  report.rms_reprojection_px = Rms(&problem, terms.reprojection, 1.0);
  report.rms_depth_px = Rms(&problem, terms.depth, 1.0);
  report.rms_semantic_m = Rms(&problem, terms.semantic, 1.0 / sqrt_lambda);

  result.front = front_initial;
  result.back = back_initial;
  StoreParams(params[0], &result.front);
  StoreParams(params[1], &result.back);
  result.front.Reindex();
  result.back.Reindex();
  result.front_semantics = result.front_semantics_initial;
  result.back_semantics = result.back_semantics_initial;
  MoveSemanticsWithCameras(front_initial, result.front,
                           &result.front_semantics);
  MoveSemanticsWithCameras(back_initial, result.back, &result.back_semantics);
  result.alignment_final =
      ComputeRowAlignment(result.front_semantics, result.back_semantics,
                          options.default_measurement_height_m);

  for (size_t i = 0; i < objects.size(); ++i) {
    const ObjectBlock& o = *objects[i];
    SemanticObjectResult r;
    r.tree_id = o.tree_id;
    r.kind = o.kind;
    r.object_from_world_initial = o.initial;
    r.object_from_world = GetPose(o);
    r.radius_or_t_s = o.shape;
    r.num_front_points = o.num_front;
    r.num_back_points = o.num_back;
    r.rms_phi_initial_m = obj_rms_initial[i];
    r.rms_phi_m = Rms(&problem, o.residuals, 1.0 / sqrt_lambda);
    const Rigid3d world_from_object = r.object_from_world.Inverse();
    const Eigen::Matrix3d rw = world_from_object.RotationMatrix();
    r.cylinder.point = world_from_object.translation;
    r.cylinder.axis = rw.col(0);
    r.cylinder.radius = o.kind == "trunk" ? o.shape : 0.0;
    r.plane.point = world_from_object.translation;
    r.plane.normal = rw.col(2);
    result.objects.push_back(r);
  }
  report.num_missing_observation_images = sp.missing_images;
  report.time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start)
          .count();
  return result;
}

std::string SemanticBaSolveReport::ToString() const {
  std::ostringstream s;
  if (termination_type == "NOT_RUN") return "not run";
  s << num_iterations << " iterations (cap " << max_num_iterations
    << (cap_reached ? ", reached" : ", not reached") << "), "
    << termination_type << ": " << message << " cost "
    << std::setprecision(10) << initial_cost << " -> " << final_cost
    << std::setprecision(3);
  if (num_invalid_steps > 0) s << ", " << num_invalid_steps << " invalid steps";
  s << ", " << time_s << " s";
  return s.str();
}

std::string SemanticBundleAdjustmentReport::SolveLine() const {
  std::string s = "Eq. (9) solve: " + solve.ToString();
  if (prealignment_solve.termination_type != "NOT_RUN") {
    s += "; pre-alignment: " + prealignment_solve.ToString();
  }
  return s;
}

std::string SemanticBundleAdjustmentReport::ToString() const {
  std::ostringstream s;
  s << "images " << num_images << ", points " << num_points
    << ", residuals: reprojection " << num_reprojection_residuals << ", depth "
    << num_depth_residuals << " (" << depth_residual_kind << ", "
    << num_depth_gated << " gated), semantic "
    << num_semantic_residuals << " on " << num_objects << " objects ("
    << num_missing_observation_images
    << " observations of images not in the models)\n"
    << "rms reprojection " << rms_reprojection_px_initial << " -> "
    << rms_reprojection_px << " px, depth " << rms_depth_px_initial << " -> "
    << rms_depth_px << " px, semantic " << rms_semantic_m_initial * 1000
    << " -> " << rms_semantic_m * 1000 << " mm\n"
    << "Eq. (9) solve: " << solve.ToString() << "\n"
    << "total " << time_s << " s";
  if (num_axis_residuals > 0) {
    s << "\npre-alignment: " << num_axis_residuals << " axis residuals, "
      << prealignment_solve.ToString();
  }
  s << "\nframe correlation " << frame_correlation << " (estimated "
    << frame_correlation_estimated << ": sigma within a frame "
    << frame_sigma_within_m * 1000 << " mm, between frames "
    << frame_sigma_between_m * 1000 << " mm)";
  if (tilt_reset_rad > 0 || height_reset_m != 0) {
    s << "\ninitial tilt and height kept: undone " << tilt_reset_rad * 1000
      << " mrad of tilt and " << height_reset_m * 1000
      << " mm along the vertical";
  }
  return s.str();
}

std::string AlignmentToJson(const SemanticBundleAdjustmentResult& r) {
  using nlohmann::ordered_json;
  ordered_json j;
  std::set<std::string> used;
  for (const auto& o : r.objects) {
    if (o.kind == "trunk") used.insert(o.tree_id);
  }
  ordered_json trees = ordered_json::array();
  for (const auto& a : r.alignment_initial) {
    ordered_json t = {{"tree_id", a.tree_id},
                      {"measurement_height_m", a.measurement_height_m},
                      {"initial_distance_m", a.distance_m},
                      {"initial_axis_angle_deg", a.axis_angle_deg}};
    for (const auto& f : r.alignment_final) {
      if (f.tree_id != a.tree_id) continue;
      t["semantic_ba_distance_m"] = f.distance_m;
      t["semantic_ba_axis_angle_deg"] = f.axis_angle_deg;
      if (f.ground_offset_m >= 0)
        t["semantic_ba_ground_offset_m"] = f.ground_offset_m;
    }
    if (a.ground_offset_m >= 0)
      t["initial_ground_offset_m"] = a.ground_offset_m;
    t["in_semantic_ba"] = used.count(a.tree_id) > 0;
    trees.push_back(t);
  }
  j["trees"] = trees;
  auto summary = [](const std::vector<TrunkAlignment>& a) {
    const AlignmentSummary s = Summarize(a);
    return ordered_json{{"num_trees", s.num_trees},
                        {"mean_m", s.mean_m},
                        {"max_m", s.max_m},
                        {"rms_m", s.rms_m}};
  };
  j["summary"] = {{"initial", summary(r.alignment_initial)},
                  {"semantic_ba", summary(r.alignment_final)}};
  j["iteration_costs"] = r.report.iteration_costs;
  const auto& rep = r.report;
  j["report"] = {
      {"num_images", rep.num_images},
      {"num_points", rep.num_points},
      {"num_reprojection_residuals", rep.num_reprojection_residuals},
      {"num_depth_residuals", rep.num_depth_residuals},
      {"num_depth_gated", rep.num_depth_gated},
      {"depth_residual_kind", rep.depth_residual_kind},
      {"num_semantic_residuals", rep.num_semantic_residuals},
      {"num_objects", rep.num_objects},
      {"rms_reprojection_px_initial", rep.rms_reprojection_px_initial},
      {"rms_reprojection_px", rep.rms_reprojection_px},
      {"rms_depth_px_initial", rep.rms_depth_px_initial},
      {"rms_depth_px", rep.rms_depth_px},
      {"rms_semantic_m_initial", rep.rms_semantic_m_initial},
      {"rms_semantic_m", rep.rms_semantic_m},
      {"num_iterations", rep.num_iterations},
      {"converged", rep.converged},
      {"termination", rep.termination},
      {"termination_type", rep.solve.termination_type},
      {"max_num_iterations", rep.solve.max_num_iterations},
      {"iteration_cap_reached", rep.solve.cap_reached},
      {"initial_cost", rep.solve.initial_cost},
      {"final_cost", rep.solve.final_cost},
      {"num_axis_residuals", rep.num_axis_residuals},
      {"prealignment_num_iterations", rep.prealignment_num_iterations},
      {"frame_correlation", rep.frame_correlation},
      {"frame_correlation_estimated", rep.frame_correlation_estimated},
      {"frame_sigma_within_m", rep.frame_sigma_within_m},
      {"frame_sigma_between_m", rep.frame_sigma_between_m},
      {"slab_free_play_m", rep.slab_free_play_m},
      {"tilt_reset_rad", rep.tilt_reset_rad},
      {"height_reset_m", rep.height_reset_m},
      {"prealignment_termination", rep.prealignment_termination},
      {"prealignment_iteration_costs", rep.prealignment_iteration_costs},
      {"time_s", rep.time_s}};
  // Every solve in full (the flat fields above repeat the Eq. (9) solve's).
  auto solve = [](const SemanticBaSolveReport& o) {
    return ordered_json{{"num_iterations", o.num_iterations},
                        {"max_num_iterations", o.max_num_iterations},
                        {"iteration_cap_reached", o.cap_reached},
                        {"converged", o.converged},
                        {"termination_type", o.termination_type},
                        {"termination_message", o.message},
                        {"initial_cost", o.initial_cost},
                        {"final_cost", o.final_cost},
                        {"num_invalid_steps", o.num_invalid_steps},
                        {"num_unsuccessful_steps", o.num_unsuccessful_steps},
                        {"last_pose_motion_m", o.last_pose_motion_m},
                        {"linear_solver", o.linear_solver},
                        {"time_s", o.time_s}};
  };
  j["solves"] = {{"eq9", solve(rep.solve)},
                 {"prealignment", solve(rep.prealignment_solve)},
                 {"tilt_reset_object_fit", solve(rep.tilt_reset_fit_solve)}};
  ordered_json objs = ordered_json::array();
  for (const auto& o : r.objects) {
    const Eigen::Vector3d p =
        o.kind == "trunk" ? o.cylinder.point : o.plane.point;
    const Eigen::Vector3d a =
        o.kind == "trunk" ? o.cylinder.axis : o.plane.normal;
    objs.push_back(
        {{"tree_id", o.tree_id},
         {"kind", o.kind},
         {o.kind == "trunk" ? "radius_m" : "t_s_m", o.radius_or_t_s},
         {"point", {p.x(), p.y(), p.z()}},
         {o.kind == "trunk" ? "axis" : "normal", {a.x(), a.y(), a.z()}},
         {"num_front_points", o.num_front_points},
         {"num_back_points", o.num_back_points},
         {"rms_phi_initial_m", o.rms_phi_initial_m},
         {"rms_phi_m", o.rms_phi_m}});
  }
  j["objects"] = objs;
  return j.dump(1) + "\n";
}

}  // namespace treemorph
