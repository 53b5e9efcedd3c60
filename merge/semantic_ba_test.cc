#include "merge/semantic_ba.h"

#include <gtest/gtest.h>

#include <ceres/ceres.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <random>
#include <nlohmann/json.hpp>

#include "colmap_ext/depth_ba.h"
#include "colmap_ext/depth_ba_cost_functions.h"
#include "colmap_ext/model_io.h"
#include "merge/drift.h"
#include "merge/initial_transform.h"
#include "merge/merge_reconstructions.h"
#include "merge/semantic_ba_cost_functions.h"
#include "merge/synthetic_two_sided.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

SyntheticTwoSidedOptions SceneOptions() {
  SyntheticTwoSidedOptions o;
  o.num_trees = 6;
  o.feature_points_per_tree = 45;
  o.semantic_points_per_frame = 30;
  o.seed = 21;
  return o;
}

SemanticBundleAdjustmentInput MakeInput(const SyntheticTwoSidedScene& s,
                                        InitialTransformResult* initial) {
  *initial = EstimateInitialTransform(s.front_semantics, s.back_semantics);
  SemanticBundleAdjustmentInput in;
  in.front = s.front;
  in.back = s.back;
  in.front_semantics = s.front_semantics;
  in.back_semantics = s.back_semantics;
  in.front_depth = s.front_depth;
  in.back_depth = s.back_depth;
  in.front_from_back = initial->front_from_back;
  in.excluded = initial->rejected;
  return in;
}

// One side (0 front, 1 back) of a result and of the truth `s`, with the
// truth's side frame in the world (= the merged front frame).
struct SideVsTruth {
  const Reconstruction& e;
  const Reconstruction& t;
  Rigid3d world_from_side;
};
SideVsTruth Side(const SyntheticTwoSidedScene& s,
                 const SemanticBundleAdjustmentResult& r, int side) {
  return {side == 0 ? r.front : r.back, side == 0 ? s.front : s.back,
          side == 0 ? Rigid3d() : s.front_from_back_true()};
}

// ATE of every camera of both sides (merged frame) against the truth.
// `s` holds the true (drift-free) poses.
double CameraAte(const SyntheticTwoSidedScene& s,
                 const SemanticBundleAdjustmentResult& r) {
  std::vector<Eigen::Vector3d> est, truth;
  for (int side = 0; side < 2; ++side) {
    const auto [e, t, world_from_side] = Side(s, r, side);
    for (const auto& im : e.images) {
      est.push_back(e.ProjectionCenter(im.image_id));
      truth.push_back(world_from_side *
                      t.ProjectionCenter(t.FindImageByName(im.name)->image_id));
    }
  }
  return ComputeTrajectoryError(est, truth).rms_m;
}

SemanticBundleAdjustmentOptions Quiet() {
  SemanticBundleAdjustmentOptions o;
  o.print_progress = false;
  return o;
}

TEST(SemanticBa, RemovesInjectedDriftMisalignment) {
  SyntheticTwoSidedScene s = MakeSyntheticTwoSidedScene(SceneOptions());
  const SyntheticTwoSidedScene truth = s;
  DriftOptions d;
  d.yaw_deg_per_10m = 3.0;
  d.walk_sigma_m_per_sqrt_m = 0.004;
  d.seed = 5;
  const DriftReport drift = InjectDrift(d, &s.back, &s.back_semantics);
  InitialTransformResult initial;
  const SemanticBundleAdjustmentInput in = MakeInput(s, &initial);
  ASSERT_TRUE(initial.ok()) << initial.message;

  SemanticBundleAdjustmentOptions opt = Quiet();
  opt.max_num_iterations = 200;
  const SemanticBundleAdjustmentResult r = SemanticBundleAdjust(s.rig, in, opt);
  const AlignmentSummary before = Summarize(r.alignment_initial);
  const AlignmentSummary after = Summarize(r.alignment_final);
  std::cout << "drift: max camera displacement "
            << drift.max_camera_displacement_m * 1000 << " mm; trunk "
            << "misalignment mean " << before.mean_m * 1000 << " -> "
            << after.mean_m * 1000 << " mm, max " << before.max_m * 1000
            << " -> " << after.max_m * 1000 << " mm\n"
            << r.report.ToString() << std::endl;
  ASSERT_EQ(after.num_trees, 6u);
  // The scene really is misaligned at the cm level after the rigid
  // alignment, and semantic BA brings it below 5 mm and at least 5x down.
  EXPECT_GT(before.mean_m, 0.005);
  EXPECT_LT(after.mean_m, 0.005);
  EXPECT_LT(after.mean_m, before.mean_m / 5);
  EXPECT_LT(after.max_m, 0.01);
  // Per-iteration costs, decreasing overall.
  ASSERT_GE(r.report.iteration_costs.size(), 2u);
  EXPECT_LT(r.report.iteration_costs.back(), r.report.iteration_costs.front());
  EXPECT_EQ(r.report.num_objects, 12u);  // 6 trunks + 6 grounds
  // The semantic residuals end near the injected noise (1 mm + pose noise).
  EXPECT_LT(r.report.rms_semantic_m, 0.004);
  // The reprojection error stays at the pixel noise level.
  EXPECT_LT(r.report.rms_reprojection_px, 1.0);

  // Without the semantic terms, Eq. (2) alone does not fix the alignment.
  SemanticBundleAdjustmentOptions plain = Quiet();
  plain.use_semantics = false;
  const auto p = SemanticBundleAdjust(s.rig, in, plain);
  EXPECT_GT(Summarize(p.alignment_final).mean_m, 2 * after.mean_m);
  std::cout << "Eq. (2) only: trunk misalignment mean "
            << Summarize(p.alignment_final).mean_m * 1000 << " mm; camera ATE "
            << CameraAte(truth, p) * 1000 << " mm vs semantic BA "
            << CameraAte(truth, r) * 1000 << " mm" << std::endl;
  EXPECT_LT(CameraAte(truth, r), CameraAte(truth, p));
}

// The sides' relative roll about the row (x) axis against the truth, in
// radians: the mean rotation error about x of the back side's cameras less
// that of the front side's.
double RelativeRollRad(const SyntheticTwoSidedScene& s,
                       const SemanticBundleAdjustmentResult& r) {
  double roll[2] = {0, 0};
  for (int side = 0; side < 2; ++side) {
    const auto [e, t, world_from_side] = Side(s, r, side);
    int n = 0;
    for (const auto& im : e.images) {
      const Eigen::Matrix3d est = im.cam_from_world.Inverse().RotationMatrix();
      const Eigen::Matrix3d truth =
          (world_from_side *
           t.FindImageByName(im.name)->cam_from_world.Inverse())
              .RotationMatrix();
      const Eigen::AngleAxisd err(est * truth.transpose());
      roll[side] += err.angle() * err.axis().x();
      ++n;
    }
    roll[side] /= std::max(n, 1);
  }
  return roll[1] - roll[0];
}

// The sides' relative height against the truth: the mean z error of the
// back side's 3D points less that of the front side's (metres).
double RelativeHeightM(const SyntheticTwoSidedScene& s,
                       const SemanticBundleAdjustmentResult& r) {
  double dz[2] = {0, 0};
  for (int side = 0; side < 2; ++side) {
    const auto [e, t, world_from_side] = Side(s, r, side);
    for (size_t i = 0; i < e.points3D.size(); ++i) {
      dz[side] +=
          e.points3D[i].xyz.z() - (world_from_side * t.points3D[i].xyz).z();
    }
    dz[side] /= std::max<size_t>(e.points3D.size(), 1);
  }
  return dz[1] - dz[0];
}

// The sides' relative tilt and height are all but unobservable in Eq. (9)
// when the annotated trunk bands are short: here 8 cm, as drawn on the
// rendered rows, seen from above with a depth camera's noise (along the
// rays, 6 mm), and the pipeline's 5 cm ground slabs. Orthogonal distances
// on such a band tilt each side's half of a trunk towards its own camera (a
// point measured too near is also too high), and the shared cylinder holds
// both halves by rolling one side about the row, by 30 mrad here and as on
// the rendered rows. keep_initial_tilt leaves the tilt and height where the
// (exact, drift-free) initial transformation put them and keeps the trunks
// aligned.
TEST(SemanticBa, ShortTrunkBandsDoNotTiltTheSidesWithTheInitialTiltKept) {
  SyntheticTwoSidedOptions so = SceneOptions();
  so.trunk_band_min_m = 0.26;
  so.trunk_band_max_m = 0.34;
  so.semantic_noise_along_ray_m = 0.006;
  so.ground_t_s_m = 0.05;
  SemanticBundleAdjustmentOptions as_solved = Quiet();
  as_solved.keep_initial_tilt = false;
  double max_height_as_solved = 0;
  for (const uint64_t seed : {21, 22, 23}) {
    so.seed = seed;
    const SyntheticTwoSidedScene s = MakeSyntheticTwoSidedScene(so);
    InitialTransformResult initial;
    const SemanticBundleAdjustmentInput in = MakeInput(s, &initial);
    ASSERT_TRUE(initial.ok()) << initial.message;
    const auto rs = SemanticBundleAdjust(s.rig, in, as_solved);
    const auto rk = SemanticBundleAdjust(s.rig, in, Quiet());
    std::cout << "seed " << seed << ": relative roll as solved "
              << RelativeRollRad(s, rs) * 1000 << " mrad, tilt kept "
              << RelativeRollRad(s, rk) * 1000 << " mrad (undone "
              << rk.report.tilt_reset_rad * 1000 << " mrad, "
              << rk.report.height_reset_m * 1000 << " mm); relative height "
              << RelativeHeightM(s, rs) * 1000 << " / "
              << RelativeHeightM(s, rk) * 1000
              << " mm; trunk misalignment after "
              << Summarize(rs.alignment_final).mean_m * 1000 << " / "
              << Summarize(rk.alignment_final).mean_m * 1000 << " mm"
              << std::endl;
    EXPECT_GT(std::abs(RelativeRollRad(s, rs)), 0.02);
    EXPECT_LT(std::abs(RelativeRollRad(s, rk)), 0.002);
    max_height_as_solved =
        std::max(max_height_as_solved, std::abs(RelativeHeightM(s, rs)));
    EXPECT_LT(std::abs(RelativeHeightM(s, rk)), 0.003);
    EXPECT_LT(Summarize(rk.alignment_final).mean_m, 0.004);
  }
  EXPECT_GT(max_height_as_solved, 0.015);
}

TEST(SemanticBa, DoesNotMakeADriftFreeSceneWorse) {
  const SyntheticTwoSidedScene s = MakeSyntheticTwoSidedScene(SceneOptions());
  InitialTransformResult initial;
  const SemanticBundleAdjustmentInput in = MakeInput(s, &initial);
  ASSERT_TRUE(initial.ok()) << initial.message;
  const auto r = SemanticBundleAdjust(s.rig, in, Quiet());
  const AlignmentSummary before = Summarize(r.alignment_initial);
  const AlignmentSummary after = Summarize(r.alignment_final);
  // 3 mm slabs around 1 mm of ground noise leave no free play: the grounds
  // hold the tilt and height, and nothing is reset.
  EXPECT_LT(r.report.slab_free_play_m, 0.01);
  EXPECT_EQ(r.report.tilt_reset_rad, 0.0);
  EXPECT_EQ(r.report.height_reset_m, 0.0);
  // The fits are exact, so the initial alignment is (nearly) perfect; the
  // adjustment moves it by at most the observation noise (1 mm).
  EXPECT_LT(before.mean_m, 1e-4);
  EXPECT_LT(after.mean_m, before.mean_m + 0.001);
  EXPECT_LT(after.max_m, 0.002);
  // The gauge camera (first front image) has not moved.
  const ModelImage* g0 = s.front.FindImageByName("000000.png");
  const ModelImage* g1 = r.front.FindImageByName("000000.png");
  ASSERT_TRUE(g0 && g1);
  EXPECT_LT(
      (g0->cam_from_world.translation - g1->cam_from_world.translation).norm(),
      1e-12);
  // Cameras: semantic BA stays as close to the truth as Eq. (2) alone.
  SemanticBundleAdjustmentOptions plain = Quiet();
  plain.use_semantics = false;
  const auto p = SemanticBundleAdjust(s.rig, in, plain);
  const double ate_sba = CameraAte(s, r), ate_plain = CameraAte(s, p);
  std::cout << "camera ATE (both sides): semantic BA " << ate_sba * 1000
            << " mm, Eq. (2) only " << ate_plain * 1000 << " mm" << std::endl;
  EXPECT_LT(ate_sba, ate_plain + 0.002);
}

// E_i keeps Eq. (2)'s association gate: depth observations of another
// surface (a keypoint on a silhouette whose depth pixel is the background;
// here every 5th of the back side's, 0.3 m too far) are left out, and the
// cameras end as close to the truth as without them; ungated, the solve
// bends the back side towards them.
TEST(SemanticBa, OtherSurfaceDepthsAreGatedAsInEq2) {
  const SyntheticTwoSidedScene s = MakeSyntheticTwoSidedScene(SceneOptions());
  InitialTransformResult initial;
  const SemanticBundleAdjustmentInput clean = MakeInput(s, &initial);
  ASSERT_TRUE(initial.ok()) << initial.message;
  SemanticBundleAdjustmentInput dirty = clean;
  size_t corrupted = 0;
  for (size_t j = 0; j < dirty.back_depth.size(); j += 5) {
    DepthObservation& o = dirty.back_depth[j];
    const double far = o.depth_m + 0.3;
    o.x_color *= far / o.depth_m;
    o.depth_m = far;
    ++corrupted;
  }
  ASSERT_GT(corrupted, 50u);
  const auto r_clean = SemanticBundleAdjust(s.rig, clean, Quiet());
  const auto r_gated = SemanticBundleAdjust(s.rig, dirty, Quiet());
  SemanticBundleAdjustmentOptions off = Quiet();
  off.depth_gate_sigmas = 0;
  const auto r_ungated = SemanticBundleAdjust(s.rig, dirty, off);
  const double ate_clean = CameraAte(s, r_clean);
  const double ate_gated = CameraAte(s, r_gated);
  const double ate_ungated = CameraAte(s, r_ungated);
  std::cout << "camera ATE: clean " << ate_clean * 1000 << " mm, gated "
            << ate_gated * 1000 << " mm, ungated " << ate_ungated * 1000
            << " mm; gated " << r_gated.report.num_depth_gated << " of "
            << corrupted << " corrupted" << std::endl;
  EXPECT_GE(r_gated.report.num_depth_gated, corrupted);
  EXPECT_EQ(r_ungated.report.num_depth_gated, 0u);
  EXPECT_LT(ate_gated, ate_clean + 0.0005);
  EXPECT_GT(ate_ungated, ate_gated + 0.001);
}

// Eq. (9)'s phi_0 is zero inside the ground slab (t_s = 5 cm, as the local
// ground fits give it), so only weak forces hold the two sides' relative
// height. Started 2.5 cm apart along the ground normal (trunks still on one
// axis line), Eq. (9) as printed ends 5 mm apart here (on the synthetic
// rows the sides slid 3-6 cm apart); with the ground-height terms they end
// within 1 mm.
TEST(SemanticBa, GroundHeightTermsKeepTheSidesAtOneHeightInsideTheSlab) {
  SyntheticTwoSidedScene s = MakeSyntheticTwoSidedScene(SceneOptions());
  for (auto* sem : {&s.front_semantics, &s.back_semantics}) {
    for (auto& g : sem->grounds) g.t_s = 0.05;
  }
  InitialTransformResult initial;
  SemanticBundleAdjustmentInput in = MakeInput(s, &initial);
  ASSERT_TRUE(initial.ok()) << initial.message;
  const Eigen::Vector3d up = s.front_semantics.grounds[0].plane.normal.normalized();
  in.front_from_back = Rigid3d(Eigen::Quaterniond::Identity(), 0.025 * up) *
                       in.front_from_back;
  const auto mean_ground_offset = [](const std::vector<TrunkAlignment>& a) {
    double sum = 0;
    int n = 0;
    for (const auto& t : a) {
      if (t.ground_offset_m < 0) continue;
      sum += t.ground_offset_m;
      ++n;
    }
    return n ? sum / n : -1.0;
  };
  SemanticBundleAdjustmentOptions printed = Quiet();
  printed.ground_height_weight = 0;
  printed.keep_initial_tilt = false;
  const auto p = SemanticBundleAdjust(s.rig, in, printed);
  SemanticBundleAdjustmentOptions heights = Quiet();
  heights.ground_height_weight = 1;
  const auto r = SemanticBundleAdjust(s.rig, in, heights);
  const double start = mean_ground_offset(p.alignment_initial);
  std::cout << "ground offset between the sides: start " << start * 1000
            << " mm, Eq. (9) as printed "
            << mean_ground_offset(p.alignment_final) * 1000
            << " mm, with the ground-height terms "
            << mean_ground_offset(r.alignment_final) * 1000 << " mm"
            << std::endl;
  EXPECT_NEAR(start, 0.025, 0.003);
  EXPECT_LT(mean_ground_offset(r.alignment_final), 0.002);
  EXPECT_LT(mean_ground_offset(r.alignment_final),
            0.5 * mean_ground_offset(p.alignment_final));
  // The trunks stay aligned.
  EXPECT_LT(Summarize(r.alignment_final).mean_m, 0.002);
}

TEST(SemanticBa, ExcludedCorrespondencesGetNoObject) {
  SyntheticTwoSidedOptions o = SceneOptions();
  o.num_trees = 3;
  const SyntheticTwoSidedScene s = MakeSyntheticTwoSidedScene(o);
  InitialTransformResult initial;
  SemanticBundleAdjustmentInput in = MakeInput(s, &initial);
  in.excluded = {"trunk:T-02", "ground:T-03"};
  SemanticBundleAdjustmentOptions q = Quiet();
  q.max_num_iterations = 2;
  const auto r = SemanticBundleAdjust(s.rig, in, q);
  EXPECT_EQ(r.report.num_objects, 4u);
  for (const auto& obj : r.objects) {
    EXPECT_FALSE(obj.kind == "trunk" && obj.tree_id == "T-02");
    EXPECT_FALSE(obj.kind == "ground" && obj.tree_id == "T-03");
    EXPECT_GT(obj.num_front_points, 0u);
    EXPECT_GT(obj.num_back_points, 0u);
  }
  const auto j = nlohmann::json::parse(AlignmentToJson(r));
  ASSERT_EQ(j["trees"].size(), 3u);
  EXPECT_FALSE(j["trees"][1]["in_semantic_ba"].get<bool>());
  EXPECT_TRUE(j["trees"][0].contains("initial_distance_m"));
  EXPECT_TRUE(j["trees"][0].contains("semantic_ba_distance_m"));
  EXPECT_EQ(j["iteration_costs"].size(), r.report.iteration_costs.size());
  // Two iterations: stopped by the cap, and alignment.json says so.
  const auto& rep = j["report"];
  EXPECT_EQ(rep["num_iterations"].get<int>(), 2);
  EXPECT_TRUE(rep["iteration_cap_reached"].get<bool>());
  EXPECT_FALSE(rep["converged"].get<bool>());
  EXPECT_EQ(rep["termination_type"].get<std::string>(), "NO_CONVERGENCE");
  EXPECT_GT(rep["initial_cost"].get<double>(), 0.0);
  EXPECT_LE(rep["final_cost"].get<double>(), rep["initial_cost"].get<double>());
  const auto& eq9 = j["solves"]["eq9"];
  EXPECT_EQ(eq9["max_num_iterations"].get<int>(), 2);
  EXPECT_FALSE(eq9["termination_message"].get<std::string>().empty());
  EXPECT_EQ(j["solves"]["prealignment"]["iteration_cap_reached"].get<bool>(),
            r.report.prealignment_solve.cap_reached);
  EXPECT_NE(r.report.SolveLine().find("2 iterations (cap 2, reached)"),
            std::string::npos)
      << r.report.SolveLine();
}

// The scene options this file's tilt test relies on are checked, each
// error naming its field.
TEST(SyntheticTwoSidedScene, RejectsBadBandNoiseAndSlab) {
  EXPECT_NO_THROW(SceneOptions().Check());
  SyntheticTwoSidedOptions o = SceneOptions();
  o.trunk_band_max_m = o.trunk_band_min_m;
  test::ExpectInvalidArgumentNaming([&] { o.Check(); }, "trunk_band_max_m");
  o = SceneOptions();
  o.trunk_band_min_m = -0.1;
  test::ExpectInvalidArgumentNaming([&] { o.Check(); }, "trunk_band_min_m");
  o = SceneOptions();
  o.semantic_noise_along_ray_m = -0.001;
  test::ExpectInvalidArgumentNaming([&] { o.Check(); },
                                    "semantic_noise_along_ray_m");
  o = SceneOptions();
  o.semantic_frame_noise_m = std::nan("");
  test::ExpectInvalidArgumentNaming([&] { MakeSyntheticTwoSidedScene(o); },
                                    "semantic_frame_noise_m");
  o = SceneOptions();
  o.ground_t_s_m = std::nan("");
  test::ExpectInvalidArgumentNaming([&] { MakeSyntheticTwoSidedScene(o); },
                                    "ground_t_s_m");
}

TEST(SemanticBa, OptionsCheckNamesTheField) {
  SemanticBundleAdjustmentOptions o;
  o.lambda_s = 0;
  test::ExpectInvalidArgumentNaming([&] { o.Check(); }, "lambda_s");
  SemanticBundleAdjustmentOptions p;
  p.max_points_per_observation = 0;
  EXPECT_THROW(p.Check(), std::invalid_argument);
  SemanticBundleAdjustmentOptions t;
  t.num_threads = 0;
  EXPECT_THROW(t.Check(), std::invalid_argument);
  SemanticBundleAdjustmentOptions h;
  h.huber_semantic_m = -1;
  EXPECT_THROW(h.Check(), std::invalid_argument);
  SemanticBundleAdjustmentOptions g;
  g.ground_height_weight = -1;
  test::ExpectInvalidArgumentNaming([&] { g.Check(); }, "ground_height_weight");
  SemanticBundleAdjustmentOptions gate;
  gate.depth_gate_sigmas = -1;
  test::ExpectInvalidArgumentNaming([&] { gate.Check(); }, "depth_gate_sigmas");
  gate = SemanticBundleAdjustmentOptions();
  gate.depth_gate_min_m = -0.1;
  test::ExpectInvalidArgumentNaming([&] { gate.Check(); }, "depth_gate_min_m");
  gate = SemanticBundleAdjustmentOptions();
  gate.sigma_disparity_px = 0;
  test::ExpectInvalidArgumentNaming([&] { gate.Check(); },
                                    "sigma_disparity_px");
  SemanticBundleAdjustmentOptions tilt;
  tilt.tilt_free_play_m = std::nan("");
  test::ExpectInvalidArgumentNaming([&] { tilt.Check(); }, "tilt_free_play_m");
  SemanticBundleAdjustmentOptions corr;
  corr.frame_point_correlation = 1.5;
  test::ExpectInvalidArgumentNaming([&] { corr.Check(); },
                                    "frame_point_correlation");
  SemanticBundleAdjustmentOptions solver;
  solver.linear_solver = "cgnr";
  test::ExpectInvalidArgumentNaming([&] { solver.Check(); }, "linear_solver");
  solver = SemanticBundleAdjustmentOptions();
  solver.max_trust_region_radius = 0;
  test::ExpectInvalidArgumentNaming([&] { solver.Check(); },
                                    "max_trust_region_radius");
  solver = SemanticBundleAdjustmentOptions();
  solver.pose_motion_tolerance_m = -1;
  test::ExpectInvalidArgumentNaming([&] { solver.Check(); },
                                    "pose_motion_tolerance_m");
  solver = SemanticBundleAdjustmentOptions();
  solver.best_cost_window = -1;
  test::ExpectInvalidArgumentNaming([&] { solver.Check(); },
                                    "best_cost_window");
}

// Variance components with known answers: frames of 20-60 points, a common
// error per frame (sigma_b) and one per point (sigma_w), every (object,
// side) cell with its own offset, which the estimate must ignore.
TEST(FrameCorrelation, RecoversKnownVarianceComponents) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_int_distribution<int> size(20, 60);
  struct Case {
    double sigma_b, sigma_w;
  };
  for (const Case c : {Case{0.0, 0.002}, Case{0.002, 0.002},
                       Case{0.004, 0.001}, Case{0.001, 0.003}}) {
    std::vector<FrameResiduals> frames;
    for (size_t cell = 0; cell < 16; ++cell) {
      const double cell_offset = 0.003 * gauss(rng);
      for (int f = 0; f < 25; ++f) {
        FrameResiduals fr{cell, {}};
        const double b = c.sigma_b * gauss(rng);
        const int n = size(rng);
        for (int k = 0; k < n; ++k) {
          fr.r.push_back(cell_offset + b + c.sigma_w * gauss(rng));
        }
        frames.push_back(fr);
      }
    }
    const FrameCorrelation fc = EstimateFrameCorrelation(frames, 1.0);
    // Sampling error of the estimates, 400 frames of ~40 points in 16
    // cells: sigma_w ~ 1 / sqrt(2 * 15600) = 0.6 % relative, sigma_b ~
    // 1 / sqrt(2 * 384) = 3.6 % (plus sigma_w / sqrt(40) = 0.16 sigma_w of
    // noise in each frame mean), rho ~ 0.01-0.02. The bounds are 4-8 of
    // those.
    const double rho = c.sigma_b * c.sigma_b /
                       (c.sigma_b * c.sigma_b + c.sigma_w * c.sigma_w);
    std::cout << "sigma_b " << c.sigma_b * 1000 << " mm, sigma_w "
              << c.sigma_w * 1000 << " mm: rho " << fc.rho << " (true " << rho
              << "), sigma_b " << fc.sigma_between_m * 1000 << " mm, sigma_w "
              << fc.sigma_within_m * 1000 << " mm" << std::endl;
    EXPECT_EQ(fc.num_frames, 400u);
    EXPECT_NEAR(fc.rho, rho, 0.05);
    EXPECT_NEAR(fc.sigma_within_m, c.sigma_w, 0.05 * c.sigma_w);
    EXPECT_NEAR(fc.sigma_between_m, c.sigma_b, 0.15 * c.sigma_b + 2e-4);
  }
  // Too little data: no correlation claimed.
  EXPECT_EQ(EstimateFrameCorrelation({}, 1.0).rho, 0.0);
  EXPECT_EQ(EstimateFrameCorrelation({{0, {0.001, 0.002}}}, 1.0).rho, 0.0);
}

// A frame's annotated points that share one error (an offset of the whole
// depth map along the rays, 4 mm per frame and tree, against 1 mm per
// point) are estimated as strongly correlated, and weighing each frame as
// its effective number of points keeps the semantic terms from bending
// the cameras towards those offsets: the cameras end closer to the truth
// than with every point independent (Eq. (9) as printed), and the trunks
// still coincide. Independent point noise is estimated as (nearly)
// uncorrelated. (The weighting is an option: frame_point_correlation < 0.)
TEST(SemanticBa, CorrelatedFramePointsWeighAsFewerPoints) {
  SyntheticTwoSidedOptions so = SceneOptions();
  const SyntheticTwoSidedScene plain = MakeSyntheticTwoSidedScene(so);
  InitialTransformResult initial;
  SemanticBundleAdjustmentOptions estimated = Quiet();
  estimated.frame_point_correlation = -1;
  const auto rp = SemanticBundleAdjust(plain.rig, MakeInput(plain, &initial),
                                       estimated);
  std::cout << "independent points: " << rp.report.ToString() << std::endl;
  EXPECT_LT(rp.report.frame_correlation, 0.05);
  EXPECT_EQ(rp.report.frame_correlation, rp.report.frame_correlation_estimated);

  so.semantic_frame_noise_m = 0.004;
  so.semantic_points_per_frame = 50;
  const SemanticBundleAdjustmentOptions independent = Quiet();  // default 0
  double ate_weighted = 0, ate_independent = 0;
  for (const uint64_t seed : {21, 22}) {
    so.seed = seed;
    const SyntheticTwoSidedScene s = MakeSyntheticTwoSidedScene(so);
    const SemanticBundleAdjustmentInput in = MakeInput(s, &initial);
    ASSERT_TRUE(initial.ok()) << initial.message;
    const auto rw = SemanticBundleAdjust(s.rig, in, estimated);
    const auto ri = SemanticBundleAdjust(s.rig, in, independent);
    std::cout << "seed " << seed << ": rho " << rw.report.frame_correlation
              << "; camera ATE weighted " << CameraAte(s, rw) * 1000
              << " mm, independent " << CameraAte(s, ri) * 1000
              << " mm; trunk misalignment " << Summarize(rw.alignment_final).mean_m * 1000
              << " / " << Summarize(ri.alignment_final).mean_m * 1000 << " mm"
              << std::endl;
    EXPECT_GT(rw.report.frame_correlation, 0.7);
    // The default leaves Eq. (9) as printed and still reports the estimate.
    EXPECT_EQ(ri.report.frame_correlation, 0.0);
    EXPECT_EQ(ri.report.frame_correlation_estimated,
              rw.report.frame_correlation);
    EXPECT_LT(Summarize(rw.alignment_final).mean_m, 0.004);
    ate_weighted += CameraAte(s, rw);
    ate_independent += CameraAte(s, ri);
  }
  EXPECT_LT(ate_weighted, ate_independent);
}

// Known answer: a drift-free truth, strong drift injected into the back
// side, the sides aligned by the initial transformation, then Eq. (9) with
// the default options. On noise-free data the truth is the minimum (cost
// 0) and the solve must reach it: CONVERGENCE by a tolerance, not the cap,
// no invalid step, every camera within a micrometre (the trunks' front /
// back distance stays that of the sides' own fits, 20 um). The problem
// holds depth observations at the image border (31 within 3 px), whose
// points a trial step may carry out of the image: no residual of Eq. (9)
// looks anything up at a trial point (E_i compares the model point with the
// depth point measured once at the keypoint), so they stay ordinary smooth
// residuals there (SemanticBaCost.ResidualsStayTotalOutsideTheImage).
// With the noise, the error is the noise propagated through a (locally)
// linear estimator: a tenth of the noise gives a tenth of the camera error
// (here 0.23 against 2.3 mm ATE). Run as before this change (object gauge
// free, monotonic steps, Ceres' default trust region, a 50-iteration cap)
// the noise-free solve stops at the cap short of the truth.
TEST(SemanticBa, ConvergesToTheTruthOnNoiseFreeDataAndErrorScalesWithNoise) {
  struct Run {
    SemanticBundleAdjustmentResult r;
    double ate_m;
  };
  size_t near_border = 0;
  const auto run = [&](double noise_scale,
                       const SemanticBundleAdjustmentOptions& opt) {
    SyntheticTwoSidedOptions so = SceneOptions();
    so.pixel_noise_px *= noise_scale;
    so.depth_noise_m *= noise_scale;
    so.semantic_noise_m *= noise_scale;
    SyntheticTwoSidedScene s = MakeSyntheticTwoSidedScene(so);
    const SyntheticTwoSidedScene truth = s;
    DriftOptions d;
    d.yaw_deg_per_10m = 3.0;
    d.walk_sigma_m_per_sqrt_m = 0.004;
    InjectDrift(d, &s.back, &s.back_semantics);
    InitialTransformResult initial;
    const SemanticBundleAdjustmentInput in = MakeInput(s, &initial);
    EXPECT_TRUE(initial.ok()) << initial.message;
    // Depth observations within 3 px of the image border.
    near_border = 0;
    const int w = s.rig.color.width, h = s.rig.color.height;
    for (int side = 0; side < 2; ++side) {
      for (const auto& o : side == 0 ? in.front_depth : in.back_depth) {
        const Eigen::Vector2d& uv = o.uv_opencv;
        if (uv.x() < 3 || uv.y() < 3 || uv.x() > w - 4 || uv.y() > h - 4) {
          ++near_border;
        }
      }
    }
    Run out{SemanticBundleAdjust(s.rig, in, opt), 0};
    out.ate_m = CameraAte(truth, out.r);
    return out;
  };
  const Run exact = run(0.0, Quiet());
  const SemanticBaSolveReport& e = exact.r.report.solve;
  std::cout << "noise-free: " << e.ToString() << "; camera ATE "
            << exact.ate_m * 1e6 << " um; depth observations within 3 px of "
            << "the border " << near_border << std::endl;
  EXPECT_GT(near_border, 0u);
  EXPECT_EQ(e.termination_type, "CONVERGENCE") << e.message;
  EXPECT_TRUE(e.converged);
  EXPECT_FALSE(e.cap_reached);
  EXPECT_EQ(e.num_invalid_steps, 0);
  EXPECT_LT(e.final_cost, 1e-6 * e.initial_cost);
  EXPECT_LT(exact.ate_m, 1e-6);
  EXPECT_LT(Summarize(exact.r.alignment_final).max_m, 1e-4);
  EXPECT_EQ(exact.r.report.prealignment_solve.termination_type, "CONVERGENCE");

  SemanticBundleAdjustmentOptions before = Quiet();
  before.fix_object_gauge = false;
  before.nonmonotonic_steps = false;
  before.max_trust_region_radius = 1e16;  // Ceres' default
  before.pose_motion_tolerance_m = 0;
  before.max_num_iterations = 50;
  const Run old = run(0.0, before);
  std::cout << "as before: " << old.r.report.solve.ToString()
            << "; camera ATE " << old.ate_m * 1e6 << " um" << std::endl;
  EXPECT_TRUE(old.r.report.solve.cap_reached);
  EXPECT_GT(old.ate_m, 10 * exact.ate_m + 1e-6);

  const Run full = run(1.0, Quiet());
  const Run tenth = run(0.1, Quiet());
  std::cout << "camera ATE with the noise: " << full.ate_m * 1000
            << " mm, a tenth of it: " << tenth.ate_m * 1000 << " mm ("
            << full.r.report.solve.ToString() << ")" << std::endl;
  for (const Run* x : {&full, &tenth}) {
    EXPECT_TRUE(x->r.report.solve.converged) << x->r.report.solve.message;
    EXPECT_FALSE(x->r.report.solve.cap_reached);
  }
  EXPECT_LT(full.ate_m, 0.004);
  EXPECT_GT(tenth.ate_m, 0.07 * full.ate_m);
  EXPECT_LT(tenth.ate_m, 0.13 * full.ate_m);
}

// Every residual of Eq. (9) is total and smooth in the parameters: a trial
// point that carries a depth observation's 3D point out of the image (here
// one observed at the left border) evaluates like any other, and its
// residual changes continuously across the border.
TEST(SemanticBaCost, ResidualsStayTotalOutsideTheImage) {
  const SyntheticTwoSidedScene s = MakeSyntheticTwoSidedScene(SceneOptions());
  const DepthResidualModel model = MakeDepthResidualModel(s.rig);
  const ModelCamera* cam = s.front.FindCamera(s.front.images[0].camera_id);
  ASSERT_TRUE(cam);
  const CameraIntrinsics intr = IntrinsicsOf(*cam);
  // A depth observation at the left border, 1.5 m away.
  DepthObservation o;
  o.uv_opencv = Eigen::Vector2d(0.2, 200);
  o.depth_m = 1.5;
  o.x_color = o.depth_m * (s.rig.color.K().inverse() *
                           Eigen::Vector3d(o.uv_opencv.x(), o.uv_opencv.y(), 1));
  std::unique_ptr<ceres::CostFunction> depth(MakeDepthCost(model, o));
  std::unique_ptr<ceres::CostFunction> reprojection(ReprojectionCost::Create(
      intr, Eigen::Vector2d(o.uv_opencv.x() + 0.5, o.uv_opencv.y() + 0.5)));
  double q[4] = {1, 0, 0, 0}, t[3] = {0, 0, 0};
  double previous[3] = {0, 0, 0};
  // The point moves left in the image (the camera to its right), across
  // the border and well beyond it.
  for (int k = 0; k <= 40; ++k) {
    t[0] = -0.0025 * k;
    double x[3] = {o.x_color.x(), o.x_color.y(), o.x_color.z()};
    const double* params[3] = {q, t, x};
    double r[3] = {0, 0, 0}, j_q[3 * 4], j_t[3 * 3], j_x[3 * 3];
    double* jac[3] = {j_q, j_t, j_x};
    ASSERT_TRUE(depth->Evaluate(params, r, jac)) << k;
    for (int i = 0; i < depth->num_residuals(); ++i) {
      ASSERT_TRUE(std::isfinite(r[i])) << k;
      if (k > 0) {
        EXPECT_LT(std::abs(r[i] - previous[i]), 2.0) << k;
      }
      previous[i] = r[i];
    }
    for (const double v : j_t) ASSERT_TRUE(std::isfinite(v));
    double rr[2];
    ASSERT_TRUE(reprojection->Evaluate(params, rr, nullptr)) << k;
    ASSERT_TRUE(std::isfinite(rr[0]) && std::isfinite(rr[1]));
    if (k == 40) {
      EXPECT_LT(rr[0], -10.0);  // well outside the image
    }
  }
}

// The object gauge (semantic_ba_cost_functions.h, NewObjectRotationManifold):
// phi_1 of a cylinder seen from all sides at several heights has a Jacobian
// of rank 4 in the object's six pose numbers (the turn about and the slide
// along its axis are free) and of full rank 4 on the manifold; phi_0 of
// points outside a slab has rank 3 in six and full rank 3 on the manifold.
// Plus and Minus of the rotation manifold are inverse to each other.
TEST(SemanticBaGauge, ObjectManifoldsLeaveOutExactlyTheGaugeDirections) {
  const Rigid3d object_from_world(
      Eigen::Matrix3d(Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized())),
      Eigen::Vector3d(0.2, -0.4, 0.9));
  for (const bool cylinder : {true, false}) {
    double q[4] = {1, 0, 0, 0}, t[3] = {0, 0, 0};
    double aa[3], ts[3];
    const Eigen::AngleAxisd a(object_from_world.rotation);
    for (int k = 0; k < 3; ++k) {
      aa[k] = a.angle() * a.axis()[k];
      ts[k] = object_from_world.translation[k];
    }
    const double radius = 0.05, t_s = 0.01;
    const auto jacobian_rank = [&](bool manifolds, int* cols) {
      ceres::Problem problem;
      for (int i = 0; i < 24; ++i) {
        const double phi = 2 * M_PI * i / 24, h = 0.1 * (i % 4);
        // In the object frame: on the cylinder's surface (plus 1 cm), or
        // 2 cm above the slab, spread over its plane.
        const Eigen::Vector3d x_object =
            cylinder ? Eigen::Vector3d(h, (radius + 0.01) * std::cos(phi),
                                       (radius + 0.01) * std::sin(phi))
                     : Eigen::Vector3d(0.3 * std::cos(phi), 0.3 * std::sin(phi),
                                       t_s + 0.02);
        const Eigen::Vector3d x_cam = object_from_world.Inverse() * x_object;
        problem.AddResidualBlock(
            cylinder ? SemanticCylinderCost::Create(x_cam, radius, 1.0)
                     : SemanticPlaneCost::Create(x_cam, t_s, 1.0),
            nullptr, q, t, aa, ts);
      }
      problem.SetParameterBlockConstant(q);
      problem.SetParameterBlockConstant(t);
      if (manifolds) {
        problem.SetManifold(aa, NewObjectRotationManifold(cylinder));
        problem.SetManifold(ts, NewObjectTranslationManifold(cylinder));
      }
      ceres::CRSMatrix crs;
      ceres::Problem::EvaluateOptions eo;
      eo.parameter_blocks = {aa, ts};
      problem.Evaluate(eo, nullptr, nullptr, nullptr, &crs);
      Eigen::MatrixXd j = Eigen::MatrixXd::Zero(crs.num_rows, crs.num_cols);
      for (int r = 0; r < crs.num_rows; ++r) {
        for (int k = crs.rows[r]; k < crs.rows[r + 1]; ++k) {
          j(r, crs.cols[k]) = crs.values[k];
        }
      }
      *cols = crs.num_cols;
      const Eigen::JacobiSVD<Eigen::MatrixXd> svd(j);
      const Eigen::VectorXd sv = svd.singularValues();
      int rank = 0;
      for (int k = 0; k < sv.size(); ++k) rank += sv[k] > 1e-9 * sv[0];
      return rank;
    };
    int cols_ambient = 0, cols_manifold = 0;
    const int rank_ambient = jacobian_rank(false, &cols_ambient);
    const int rank_manifold = jacobian_rank(true, &cols_manifold);
    EXPECT_EQ(cols_ambient, 6);
    EXPECT_EQ(rank_ambient, cylinder ? 4 : 3);
    EXPECT_EQ(cols_manifold, cylinder ? 4 : 3);
    EXPECT_EQ(rank_manifold, cols_manifold);

    std::unique_ptr<ceres::Manifold> m(NewObjectRotationManifold(cylinder));
    const double delta[2] = {0.03, -0.02};
    double moved[3], back[2];
    ASSERT_TRUE(m->Plus(aa, delta, moved));
    ASSERT_TRUE(m->Minus(moved, aa, back));
    EXPECT_NEAR(back[0], delta[0], 1e-12);
    EXPECT_NEAR(back[1], delta[1], 1e-12);
  }
}

TEST(MergeReconstructions, UniqueIdsPrefixedNamesAndStockColmapLoadsIt) {
  SyntheticTwoSidedOptions o = SceneOptions();
  o.num_trees = 3;
  const SyntheticTwoSidedScene s = MakeSyntheticTwoSidedScene(o);
  const Reconstruction m = MergeReconstructions(s.front, s.back);
  ASSERT_EQ(m.images.size(), s.front.images.size() + s.back.images.size());
  ASSERT_EQ(m.points3D.size(),
            s.front.points3D.size() + s.back.points3D.size());
  ASSERT_EQ(m.cameras.size(), 2u);
  EXPECT_EQ(m.images.front().name, "front/000000.png");
  EXPECT_EQ(m.images[s.front.images.size()].name, "back/000000.png");
  std::set<image_t> ids;
  for (const auto& im : m.images) ids.insert(im.image_id);
  EXPECT_EQ(ids.size(), m.images.size());
  // Every track element points back at a 2D point that references it.
  for (const auto& p : m.points3D) {
    for (const auto& el : p.track) {
      const ModelImage* im = m.FindImage(el.image_id);
      ASSERT_TRUE(im);
      ASSERT_LT(el.point2D_idx, im->points2D.size());
      EXPECT_EQ(im->points2D[el.point2D_idx].point3D_id, p.point3D_id);
    }
  }
  const ModelStats stats = ComputeModelStats(m);
  EXPECT_EQ(stats.num_unprojectable_observations, 0u);

  test::TempDir dir;
  const std::string path = dir / "merged";
  WriteBinaryModel(path, m);
  const Reconstruction back_in = ReadModel(path);
  EXPECT_EQ(back_in.images.size(), m.images.size());
  const std::string colmap = test::ColmapExecutable();
  if (colmap.empty()) GTEST_SKIP() << "no colmap binary";
  const auto res =
      test::RunCommand(test::ShellQuote(colmap) + " model_analyzer --path " +
                       test::ShellQuote(path));
  ASSERT_EQ(res.exit_code, 0) << res.output;
  EXPECT_NE(
      res.output.find("Registered images: " + std::to_string(m.images.size())),
      std::string::npos)
      << res.output;
  EXPECT_NE(res.output.find("Points: " + std::to_string(m.points3D.size())),
            std::string::npos)
      << res.output;
}

}  // namespace
}  // namespace treemorph

namespace treemorph {
namespace {

// Timing on a 30-tree row (the paper's "8 minutes"); run by hand with
// --gtest_also_run_disabled_tests.
TEST(SemanticBa, DISABLED_ThirtyTreeRowTiming) {
  SyntheticTwoSidedOptions o = SceneOptions();
  o.num_trees = 30;
  SyntheticTwoSidedScene s = MakeSyntheticTwoSidedScene(o);
  const SyntheticTwoSidedScene truth = s;
  DriftOptions d;
  d.yaw_deg_per_10m = 1.0;
  d.walk_sigma_m_per_sqrt_m = 0.002;
  InjectDrift(d, &s.back, &s.back_semantics);
  const auto t0 = std::chrono::steady_clock::now();
  InitialTransformResult initial;
  const SemanticBundleAdjustmentInput in = MakeInput(s, &initial);
  const auto t1 = std::chrono::steady_clock::now();
  SemanticBundleAdjustmentOptions opt = Quiet();
  opt.max_num_iterations = 300;
  if (const char* h = std::getenv("SBA_HUBER"))
    opt.huber_semantic_m = std::atof(h);
  if (const char* f = std::getenv("SBA_FTOL"))
    opt.function_tolerance = std::atof(f);
  if (const char* l = std::getenv("SBA_LAMBDA")) opt.lambda_s = std::atof(l);
  if (std::getenv("SBA_PRINT")) opt.print_progress = true;
  const auto r = SemanticBundleAdjust(s.rig, in, opt);
  if (std::getenv("SBA_PRINT")) {
    for (size_t i = 0; i < r.alignment_initial.size(); ++i) {
      std::cout << r.alignment_initial[i].tree_id << " "
                << r.alignment_initial[i].distance_m * 1000 << " -> "
                << r.alignment_final[i].distance_m * 1000 << " mm\n";
    }
    for (const auto& ob : r.objects) {
      std::cout << ob.kind << " " << ob.tree_id << " rms phi "
                << ob.rms_phi_initial_m * 1000 << " -> " << ob.rms_phi_m * 1000
                << " mm\n";
    }
  }
  const auto t2 = std::chrono::steady_clock::now();
  std::cout << "30 trees: initial transform "
            << std::chrono::duration<double>(t1 - t0).count() << " s ("
            << initial.report.num_hypotheses << " hypotheses, "
            << initial.rejected.size() << " rejected), semantic BA "
            << std::chrono::duration<double>(t2 - t1).count() << " s\n"
            << r.report.ToString() << "\nmisalignment mean "
            << Summarize(r.alignment_initial).mean_m * 1000 << " -> "
            << Summarize(r.alignment_final).mean_m * 1000 << " mm, max "
            << Summarize(r.alignment_initial).max_m * 1000 << " -> "
            << Summarize(r.alignment_final).max_m * 1000 << " mm; ATE "
            << CameraAte(truth, r) * 1000 << " mm" << std::endl;
  EXPECT_LT(Summarize(r.alignment_final).mean_m, 0.005);
}

}  // namespace
}  // namespace treemorph

namespace treemorph {
namespace {

// Issue 6: on a 30-tree row with injected drift the rigid initial
// transformation leaves the row's ends several trunk diameters apart; Eq.
// (9) alone stalls there (each half-shell settles on the far side of the
// object cylinder); with the pre-alignment stage (default options) semantic
// BA brings every trunk below 5 mm.
TEST(SemanticBa, ThirtyTreeRowDriftIsRemoved) {
  SyntheticTwoSidedOptions o = SceneOptions();
  o.num_trees = 30;
  SyntheticTwoSidedScene s = MakeSyntheticTwoSidedScene(o);
  DriftOptions d;  // defaults: 1 deg per 10 m, 2 mm per sqrt(m)
  InjectDrift(d, &s.back, &s.back_semantics);
  InitialTransformResult initial;
  const SemanticBundleAdjustmentInput in = MakeInput(s, &initial);
  ASSERT_TRUE(initial.ok()) << initial.message;
  const auto r = SemanticBundleAdjust(s.rig, in, Quiet());
  const AlignmentSummary before = Summarize(r.alignment_initial);
  const AlignmentSummary after = Summarize(r.alignment_final);
  std::cout << "30 trees, drift: trunk misalignment mean "
            << before.mean_m * 1000 << " -> " << after.mean_m * 1000
            << " mm, max " << before.max_m * 1000 << " -> "
            << after.max_m * 1000 << " mm\n"
            << r.report.ToString() << std::endl;
  ASSERT_EQ(after.num_trees, 30u);
  EXPECT_GT(before.max_m, 0.1);  // the ends: > 2 trunk diameters
  EXPECT_LT(after.mean_m, 0.005);
  EXPECT_LT(after.mean_m, before.mean_m / 5);
  EXPECT_LT(after.max_m, 0.01);
  EXPECT_GT(r.report.num_axis_residuals, 0u);
  EXPECT_LT(r.report.rms_reprojection_px, 1.0);
}

}  // namespace
}  // namespace treemorph
