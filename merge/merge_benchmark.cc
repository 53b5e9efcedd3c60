#include "merge/merge_benchmark.h"

#include <chrono>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "merge/initial_transform.h"
#include "merge/semantic_transform.h"

namespace treemorph {

namespace {

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
      .count();
}

// Camera ATE of the merged row (front + back in the front frame) against the
// truth (`truth` holds the generated cameras, the back in its own frame).
TrajectoryError MergedCameraAte(const SyntheticTwoSidedScene& truth,
                                const Reconstruction& front,
                                const Reconstruction& back_in_front) {
  std::vector<Eigen::Vector3d> est, gt;
  for (int side = 0; side < 2; ++side) {
    const Reconstruction& e = side == 0 ? front : back_in_front;
    const Reconstruction& t = side == 0 ? truth.front : truth.back;
    const Rigid3d world_from_side =
        side == 0 ? Rigid3d() : truth.front_from_back_true();
    for (const auto& im : e.images) {
      const ModelImage* ti = t.FindImageByName(im.name);
      if (!ti) continue;
      est.push_back(e.ProjectionCenter(im.image_id));
      gt.push_back(world_from_side * t.ProjectionCenter(ti->image_id));
    }
  }
  return ComputeTrajectoryError(est, gt);
}

// A side's dense cloud in its world frame: each frame's samples carried by
// the frame's (estimated) pose.
std::vector<Eigen::Vector3d> SideCloud(
    const Reconstruction& rec, const std::vector<ObjectObservation>& surface,
    const Rigid3d& new_from_side) {
  std::vector<Eigen::Vector3d> out;
  for (const auto& ob : surface) {
    const ModelImage* im = rec.FindImageByName(ob.image_name);
    if (!im) continue;
    const Rigid3d world_from_cam = new_from_side * im->cam_from_world.Inverse();
    for (const auto& x : ob.points_in_camera) out.push_back(world_from_cam * x);
  }
  return out;
}

MergeVariantResult RigidVariant(const std::string& name,
                                const std::string& description,
                                const SyntheticTwoSidedScene& truth,
                                const SyntheticTwoSidedScene& s,
                                const Rigid3d& front_from_back,
                                double default_height_m) {
  MergeVariantResult v;
  v.name = name;
  v.description = description;
  SideSemantics back_sem = s.back_semantics;
  TransformSideSemantics(front_from_back, &back_sem);
  v.trunks = Summarize(
      ComputeRowAlignment(s.front_semantics, back_sem, default_height_m));
  Reconstruction back = s.back;
  TransformReconstruction(front_from_back, &back);
  back.Reindex();
  const TrajectoryError ate = MergedCameraAte(truth, s.front, back);
  v.ate_rms_m = ate.rms_m;
  v.ate_max_m = ate.max_m;
  return v;
}

}  // namespace

void MergeBenchmarkOptions::Check() const {
  scene.Check();
  drift_options.Check();
  semantic_ba.Check();
  icp.Check();
  if (run_icp && scene.surface_points_per_frame < 1) {
    throw std::invalid_argument(
        "MergeBenchmarkOptions.scene.surface_points_per_frame must be at least "
        "1 for the ICP variant");
  }
}

MergeBenchmarkResult RunMergeBenchmark(const MergeBenchmarkOptions& options) {
  options.Check();
  MergeBenchmarkResult result;
  const SyntheticTwoSidedScene truth =
      MakeSyntheticTwoSidedScene(options.scene);
  SyntheticTwoSidedScene s = truth;
  result.num_trees = truth.trees.size();
  result.num_images = truth.front.images.size() + truth.back.images.size();
  SemanticBundleAdjustmentOptions quiet = options.semantic_ba;
  quiet.print_progress = false;

  if (options.presolve_sides) {
    const auto t0 = std::chrono::steady_clock::now();
    SemanticBundleAdjustmentInput in;
    in.front = s.front;
    in.back = s.back;
    in.front_semantics = s.front_semantics;
    in.back_semantics = s.back_semantics;
    in.front_depth = s.front_depth;
    in.back_depth = s.back_depth;
    SemanticBundleAdjustmentOptions eq2 = quiet;
    eq2.use_semantics = false;
    const SemanticBundleAdjustmentResult r =
        SemanticBundleAdjust(s.rig, in, eq2);
    s.front = r.front;
    s.back = r.back;
    s.front_semantics = r.front_semantics;
    s.back_semantics = r.back_semantics;
    result.presolve_time_s = Seconds(t0);
  }
  if (options.drift) {
    const DriftReport d =
        InjectDrift(options.drift_options, &s.back, &s.back_semantics);
    result.drift_max_camera_displacement_m = d.max_camera_displacement_m;
    result.drift_final_yaw_deg = d.final_yaw_deg;
  }
  const double h = options.semantic_ba.default_measurement_height_m;

  // (a)
  const auto t_a = std::chrono::steady_clock::now();
  const InitialTransformResult initial =
      EstimateInitialTransform(s.front_semantics, s.back_semantics);
  const double time_a = Seconds(t_a);
  result.initial_transform_status = InitialTransformStatusName(initial.status);
  if (!initial.ok()) {
    throw std::runtime_error("initial transformation failed: " +
                             initial.message);
  }
  MergeVariantResult a =
      RigidVariant("a", "initial transformation only (Eqs. (5)-(7))", truth, s,
                   initial.front_from_back, h);
  a.time_s = time_a;
  a.note = std::to_string(initial.rejected.size()) + " rejected";
  result.variants.push_back(a);

  // (b)
  if (options.run_icp) {
    const auto t_b = std::chrono::steady_clock::now();
    const std::vector<Eigen::Vector3d> front_cloud =
        SideCloud(s.front, s.front_surface, Rigid3d());
    const std::vector<Eigen::Vector3d> back_cloud =
        SideCloud(s.back, s.back_surface, initial.front_from_back);
    const IcpResult icp =
        AlignPointCloudsIcp(back_cloud, front_cloud, options.icp);
    const double time_b = Seconds(t_b);
    MergeVariantResult b = RigidVariant(
        "b", "(a) + rigid point-to-point ICP of the side clouds (PCL)", truth,
        s, icp.target_from_source * initial.front_from_back, h);
    b.time_s = time_a + time_b;
    std::ostringstream note;
    note << (icp.converged ? "converged" : "not converged") << ", "
         << icp.num_source << "/" << icp.num_target
         << " points after the voxel grid, fitness " << icp.fitness_m2
         << " m^2";
    b.note = note.str();
    result.variants.push_back(b);
  }

  // (d), (d0)
  SemanticBundleAdjustmentInput in;
  in.front = s.front;
  in.back = s.back;
  in.front_semantics = s.front_semantics;
  in.back_semantics = s.back_semantics;
  in.front_depth = s.front_depth;
  in.back_depth = s.back_depth;
  in.front_from_back = initial.front_from_back;
  in.excluded = initial.rejected;
  for (int k = 0; k < (options.run_without_prealignment ? 2 : 1); ++k) {
    SemanticBundleAdjustmentOptions o = quiet;
    if (k == 1) o.prealignment = false;
    const auto t_d = std::chrono::steady_clock::now();
    const SemanticBundleAdjustmentResult r = SemanticBundleAdjust(s.rig, in, o);
    MergeVariantResult d;
    d.name = k == 0 ? "d" : "d0";
    d.description = k == 0 ? "(a) + semantic BA (Eq. (9), pre-alignment)"
                           : "(a) + Eq. (9) without pre-alignment";
    d.time_s = time_a + Seconds(t_d);
    d.trunks = Summarize(r.alignment_final);
    const TrajectoryError ate = MergedCameraAte(truth, r.front, r.back);
    d.ate_rms_m = ate.rms_m;
    d.ate_max_m = ate.max_m;
    std::ostringstream note;
    note << r.report.num_iterations << " iterations";
    if (k == 0)
      note << " (+" << r.report.prealignment_num_iterations
           << " pre-alignment)";
    note << ", " << (r.report.converged ? "converged" : "not converged");
    d.note = note.str();
    result.variants.push_back(d);
  }
  return result;
}

std::string MergeBenchmarkToJson(const MergeBenchmarkOptions& options,
                                 const MergeBenchmarkResult& r) {
  using nlohmann::ordered_json;
  ordered_json j;
  j["num_trees"] = r.num_trees;
  j["num_images"] = r.num_images;
  j["seed"] = options.scene.seed;
  j["drift"] = options.drift;
  if (options.drift) {
    j["drift_options"] = {
        {"yaw_deg_per_10m", options.drift_options.yaw_deg_per_10m},
        {"walk_sigma_m_per_sqrt_m",
         options.drift_options.walk_sigma_m_per_sqrt_m},
        {"seed", options.drift_options.seed}};
    j["drift_max_camera_displacement_m"] = r.drift_max_camera_displacement_m;
    j["drift_final_yaw_deg"] = r.drift_final_yaw_deg;
  }
  j["presolve_sides"] = options.presolve_sides;
  j["presolve_time_s"] = r.presolve_time_s;
  j["initial_transform_status"] = r.initial_transform_status;
  ordered_json vs = ordered_json::array();
  for (const auto& v : r.variants) {
    vs.push_back({{"variant", v.name},
                  {"description", v.description},
                  {"num_trees", v.trunks.num_trees},
                  {"trunk_mean_m", v.trunks.mean_m},
                  {"trunk_max_m", v.trunks.max_m},
                  {"ate_rms_m", v.ate_rms_m},
                  {"ate_max_m", v.ate_max_m},
                  {"time_s", v.time_s},
                  {"note", v.note}});
  }
  j["variants"] = vs;
  return j.dump(1) + "\n";
}

}  // namespace treemorph
