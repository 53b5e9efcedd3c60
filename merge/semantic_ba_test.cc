#include "merge/semantic_ba.h"

#include <gtest/gtest.h>

#include <chrono>
#include <random>
#include <nlohmann/json.hpp>

#include "colmap_ext/model_io.h"
#include "merge/drift.h"
#include "merge/initial_transform.h"
#include "merge/merge_reconstructions.h"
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
