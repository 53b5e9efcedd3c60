// Known-answer tests of the fast single-side path: guided matching against
// exact correspondences, pair verification, RGB-D odometry on a synthetic
// row with exact poses (error bounds from the noise), pair selection on a
// known two-pass trajectory, and the fallback on a stretch without depth.
//
// The synthetic row: world x along the row, y across (the trunk line at
// y = 1.3 m), z up. Textured points on the trunk-line plane, on ground and on
// eight trunks, each with its own SIFT-like descriptor; a frame observes the
// points in its view with pixel noise, descriptor noise and stereo depth
// noise sigma_z = z^2 sigma_d / (f b).

#include <gtest/gtest.h>

#include <array>
#include <iostream>
#include <map>
#include <random>
#include <set>

#include "colmap_ext/guided_matching.h"
#include "colmap_ext/pair_selection.h"
#include "colmap_ext/rgbd_odometry.h"
#include "colmap_ext/rgbd_sfm.h"

namespace treemorph {
namespace {

constexpr double kFocal = 500;
constexpr double kPixelNoise = 0.3;      // px
constexpr double kDisparitySigma = 0.08;  // px
constexpr double kBaseline = 0.07;       // m

CameraIntrinsics Camera() {
  CameraIntrinsics c;
  c.model = CameraModelId::kPinhole;
  c.width = 640;
  c.height = 480;
  c.params = {kFocal, kFocal, 319.5, 239.5};
  return c;
}

// A camera at `centre` looking along +y (across the row), tilted down by
// `tilt` radians, with a small yaw.
Rigid3d WorldFromCamera(const Eigen::Vector3d& centre, double tilt, double yaw) {
  Eigen::Matrix3d r;
  // Columns: camera x (right), y (down), z (forward) in the world.
  r.col(0) = Eigen::Vector3d(1, 0, 0);
  r.col(1) = Eigen::Vector3d(0, 0, -1);
  r.col(2) = Eigen::Vector3d(0, 1, 0);
  const Eigen::Matrix3d tilt_r =
      Eigen::AngleAxisd(-tilt, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Matrix3d yaw_r =
      Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return Rigid3d(Eigen::Matrix3d(yaw_r * tilt_r * r), centre);
}

struct Scene {
  std::vector<Eigen::Vector3d> points;
  std::vector<std::array<float, 128>> descriptors;
};

Scene MakeScene(std::mt19937_64& rng) {
  Scene s;
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> n(0, 1);
  auto add = [&](const Eigen::Vector3d& x) {
    s.points.push_back(x);
    std::array<float, 128> d;
    double norm = 0;
    for (float& v : d) {
      v = static_cast<float>(std::abs(n(rng)));
      norm += v * v;
    }
    for (float& v : d) v = static_cast<float>(v / std::sqrt(norm));
    s.descriptors.push_back(d);
  };
  // The trunk-line plane (hedge of leaves), 12 m x 2.8 m, with relief.
  for (int k = 0; k < 16000; ++k) {
    const double x = -2 + 14 * u(rng), z = 2.8 * u(rng);
    add(Eigen::Vector3d(x, 1.3 + 0.15 * std::sin(3 * x) * std::cos(2 * z), z));
  }
  // Ground between camera and row.
  for (int k = 0; k < 6000; ++k) {
    add(Eigen::Vector3d(-2 + 14 * u(rng), 0.3 + 1.0 * u(rng), 0.0));
  }
  // Trunks in front of the plane.
  for (int t = 0; t < 8; ++t) {
    for (int k = 0; k < 300; ++k) {
      const double a = M_PI * (0.5 + u(rng)), z = 0.9 * u(rng);
      add(Eigen::Vector3d(1.0 + t + 0.03 * std::cos(a), 1.15 + 0.03 * std::sin(a), z));
    }
  }
  return s;
}

// Observations of `scene` in a frame; truth[k] = scene point of keypoint k.
FrameFeatures Observe(const Scene& scene, const Rigid3d& world_from_cam,
                      std::mt19937_64& rng, bool with_depth,
                      std::vector<int>* truth) {
  const CameraIntrinsics camera = Camera();
  std::normal_distribution<double> n(0, 1);
  FrameFeatures f;
  std::vector<std::array<uint8_t, 128>> desc;
  const Rigid3d cam_from_world = world_from_cam.Inverse();
  truth->clear();
  for (size_t p = 0; p < scene.points.size(); ++p) {
    const Eigen::Vector3d x = cam_from_world * scene.points[p];
    Eigen::Vector2d uv;
    if (x.z() < 0.3 || x.z() > 5 || !camera.ImageFromCamera(x, &uv)) continue;
    uv += kPixelNoise * Eigen::Vector2d(n(rng), n(rng));
    if (uv.x() < 2 || uv.y() < 2 || uv.x() > 637 || uv.y() > 477) continue;
    f.xy.push_back(uv);
    const double sigma_z = x.z() * x.z() * kDisparitySigma / (kFocal * kBaseline);
    f.depth.push_back(with_depth ? static_cast<float>(x.z() + sigma_z * n(rng)) : 0.f);
    std::array<uint8_t, 128> d;
    for (int c = 0; c < 128; ++c) {
      const double v = 512.0 * scene.descriptors[p][c] + 6.0 * n(rng);
      d[c] = static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L));
    }
    desc.push_back(d);
    truth->push_back(static_cast<int>(p));
  }
  f.descriptors = DescriptorMatrix(desc.size(), 128);
  for (size_t k = 0; k < desc.size(); ++k) {
    for (int c = 0; c < 128; ++c) f.descriptors(k, c) = desc[k][c];
  }
  return f;
}

// Coarse depth of a frame, rendered from the scene's surfaces (the plane and
// the ground; trunks are too thin for an 8 px grid to matter).
CoarseDepth RenderCoarse(const Rigid3d& world_from_cam, int stride) {
  const CameraIntrinsics camera = Camera();
  CoarseDepth c;
  c.stride = stride;
  c.depth = cv::Mat((camera.height + stride - 1) / stride,
                    (camera.width + stride - 1) / stride, CV_32F, cv::Scalar(0));
  const Eigen::Matrix3d r = world_from_cam.RotationMatrix();
  for (int v = 0; v < c.depth.rows; ++v) {
    for (int u = 0; u < c.depth.cols; ++u) {
      const Eigen::Vector2d nrm = camera.CameraFromImage(
          Eigen::Vector2d(u * stride, v * stride));
      const Eigen::Vector3d ray = r * Eigen::Vector3d(nrm.x(), nrm.y(), 1);
      const Eigen::Vector3d o = world_from_cam.translation;
      double best = 1e9;
      if (ray.y() > 1e-6) {  // plane y = 1.3 (relief ignored)
        const double t = (1.3 - o.y()) / ray.y();
        const Eigen::Vector3d x = o + t * ray;
        if (t > 0 && x.z() >= 0 && x.z() <= 2.8) best = std::min(best, t);
      }
      if (ray.z() < -1e-6) {  // ground z = 0
        const double t = -o.z() / ray.z();
        if (t > 0) best = std::min(best, t);
      }
      if (best < 6) c.depth.at<float>(v, u) = static_cast<float>(best);  // t = z
    }
  }
  return c;
}

double RotationErrorDeg(const Rigid3d& a, const Rigid3d& b) {
  return a.rotation.angularDistance(b.rotation) * 180.0 / M_PI;
}

// The two-pass trajectory of one side: a low pass along +x, the stick
// raised, and a high pass back along -x (tilted down), 10 cm per frame.
std::vector<Rigid3d> TwoPassTrajectory(int frames_per_pass, std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  std::vector<Rigid3d> poses;
  for (int k = 0; k < frames_per_pass; ++k) {
    const double x = -0.5 + 0.1 * k;
    poses.push_back(WorldFromCamera(
        Eigen::Vector3d(x, 0.0 + 0.01 * n(rng), 0.9 + 0.01 * n(rng)),
        0.2 + 0.01 * n(rng), 0.01 * n(rng)));
  }
  const double x_end = -0.5 + 0.1 * (frames_per_pass - 1);
  for (int k = 1; k <= 6; ++k) {  // raising the stick
    poses.push_back(WorldFromCamera(Eigen::Vector3d(x_end, 0.0, 0.9 + 0.7 * k / 6.0),
                                    0.2 + 0.01 * k, 0.0));
  }
  for (int k = 0; k < frames_per_pass; ++k) {
    const double x = x_end - 0.1 * k;
    poses.push_back(WorldFromCamera(
        Eigen::Vector3d(x, 0.0 + 0.01 * n(rng), 1.6 + 0.01 * n(rng)),
        0.3 + 0.01 * n(rng), 0.01 * n(rng)));
  }
  return poses;
}

// --- guided matching ------------------------------------------------------

TEST(GuidedMatching, RecoversTheExactCorrespondencesUnderThePredictedPose) {
  std::mt19937_64 rng(7);
  const Scene scene = MakeScene(rng);
  const Rigid3d w1 = WorldFromCamera(Eigen::Vector3d(2, 0, 0.9), 0.2, 0.0);
  const Rigid3d w2 = WorldFromCamera(Eigen::Vector3d(2.12, 0.02, 0.91), 0.21, 0.02);
  std::vector<int> t1, t2;
  const FrameFeatures f1 = Observe(scene, w1, rng, true, &t1);
  const FrameFeatures f2 = Observe(scene, w2, rng, true, &t2);
  const CameraIntrinsics camera = Camera();
  const KeypointGrid g1(f1.xy, 640, 480), g2(f2.xy, 640, 480);
  std::map<int, int> index2;  // scene point -> keypoint of frame 2
  for (size_t k = 0; k < t2.size(); ++k) index2[t2[k]] = static_cast<int>(k);
  size_t common = 0;
  for (const int p : t1) common += index2.count(p);
  ASSERT_GT(common, 1000u);

  // Predicted pose off by 1 cm and 0.3 degrees: within an 8 px radius.
  Rigid3d predicted = w2.Inverse() * w1;
  predicted.translation += Eigen::Vector3d(0.01, 0, 0);
  predicted.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(0.005, Eigen::Vector3d::UnitY())) *
      predicted.rotation;
  GuidedMatchingOptions o;
  o.radius_px = 12;
  const MatchMatrix m = GuidedMatch(f1, f2, camera, predicted, g1, g2, o);
  size_t correct = 0;
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    correct += t1[m(r, 0)] == t2[m(r, 1)];
  }
  // Descriptor noise (6 per dimension, distance ~96) against unrelated
  // descriptors (~430): every found match is right, nearly every true one
  // found.
  EXPECT_GE(static_cast<double>(correct), 0.995 * m.rows());
  EXPECT_GE(static_cast<double>(correct), 0.97 * common);

  // Verification: the pose from P3P RANSAC + LM is within the noise.
  PairVerificationOptions v;
  const PairVerification pv =
      VerifyPairWithDepth(f1, f2, camera, m, &g1, &g2, o, v);
  ASSERT_TRUE(pv.success);
  const Rigid3d truth = w2.Inverse() * w1;
  // ~1000 points, 4-6 mm depth noise each: the translation is known to
  // ~6 mm / sqrt(1000) x a geometry factor; 2 mm is a wide bound.
  EXPECT_LT((pv.cam2_from_cam1.translation - truth.translation).norm(), 0.002);
  EXPECT_LT(RotationErrorDeg(pv.cam2_from_cam1, truth), 0.05);
  EXPECT_GE(pv.inlier_matches.rows(), static_cast<Eigen::Index>(0.95 * correct));
  EXPECT_LT(pv.rms_error_px, 1.0);
}

TEST(GuidedMatching, KeypointsWithoutDepthAreMatchedFromTheOtherImage) {
  std::mt19937_64 rng(8);
  const Scene scene = MakeScene(rng);
  const Rigid3d w1 = WorldFromCamera(Eigen::Vector3d(3, 0, 0.9), 0.2, 0.0);
  const Rigid3d w2 = WorldFromCamera(Eigen::Vector3d(3.1, 0, 0.9), 0.2, 0.0);
  std::vector<int> t1, t2;
  const FrameFeatures f1 = Observe(scene, w1, rng, false, &t1);  // no depth
  const FrameFeatures f2 = Observe(scene, w2, rng, true, &t2);
  const KeypointGrid g1(f1.xy, 640, 480), g2(f2.xy, 640, 480);
  GuidedMatchingOptions o;
  const MatchMatrix m = GuidedMatch(f1, f2, Camera(), w2.Inverse() * w1, g1, g2, o);
  ASSERT_GT(m.rows(), 500);
  size_t correct = 0;
  for (Eigen::Index r = 0; r < m.rows(); ++r) correct += t1[m(r, 0)] == t2[m(r, 1)];
  EXPECT_GE(static_cast<double>(correct), 0.995 * m.rows());
}

TEST(GuidedMatching, KeypointsWithADepthBracketAreMatchedAlongTheirSegment) {
  // Keypoints on depth edges have no valid depth of their own; their
  // neighbourhood's nearest and farthest depth bracket them, here +-15 %.
  std::mt19937_64 rng(10);
  const Scene scene = MakeScene(rng);
  const Rigid3d w1 = WorldFromCamera(Eigen::Vector3d(4, 0, 0.9), 0.2, 0.0);
  const Rigid3d w2 = WorldFromCamera(Eigen::Vector3d(4.3, 0, 0.9), 0.2, 0.05);
  std::vector<int> t1, t2;
  FrameFeatures f1 = Observe(scene, w1, rng, true, &t1);
  FrameFeatures f2 = Observe(scene, w2, rng, false, &t2);
  f1.depth_near.assign(f1.size(), 0.f);
  f1.depth_far.assign(f1.size(), 0.f);
  for (int k = 0; k < f1.size(); ++k) {
    f1.depth_near[k] = 0.85f * f1.depth[k];
    f1.depth_far[k] = 1.15f * f1.depth[k];
    f1.depth[k] = 0.f;
  }
  const KeypointGrid g1(f1.xy, 640, 480), g2(f2.xy, 640, 480);
  const Rigid3d truth = w2.Inverse() * w1;
  const MatchMatrix m = GuidedMatch(f1, f2, Camera(), truth, g1, g2,
                                    GuidedMatchingOptions());
  ASSERT_GT(m.rows(), 400);
  size_t correct = 0;
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    correct += t1[m(r, 0)] == t2[m(r, 1)];
    // The segment distance of a right match is the pixel noise.
    if (t1[m(r, 0)] == t2[m(r, 1)]) {
      EXPECT_LT(MatchError(f1, f2, Camera(), truth, m(r, 0), m(r, 1)), 2.0);
    }
  }
  EXPECT_GE(static_cast<double>(correct), 0.99 * m.rows());
}

TEST(GuidedMatching, ALoneCandidateLosesToABetterOneJustOutsideTheRadius) {
  // The ratio test looks ratio_margin_px wider than the search: a
  // wrong keypoint alone within the radius is not accepted when a better
  // descriptor sits just outside it (the prediction is off, the match is
  // ambiguous).
  FrameFeatures f1, f2;
  f1.xy = {Eigen::Vector2d(320, 240)};
  f1.depth = {1.5f};
  f1.descriptors = DescriptorMatrix::Constant(1, 128, 20);
  f2.xy = {Eigen::Vector2d(324, 240), Eigen::Vector2d(336, 240)};
  f2.depth = {0.f, 0.f};
  f2.descriptors = DescriptorMatrix::Constant(2, 128, 20);
  f2.descriptors.row(0).setConstant(40);  // distance 226: wrong but close
  const KeypointGrid g1(f1.xy, 640, 480), g2(f2.xy, 640, 480);
  GuidedMatchingOptions o;  // radius 8, second best within 8 + 24
  EXPECT_EQ(GuidedMatch(f1, f2, Camera(), Rigid3d(), g1, g2, o).rows(), 0);
  o.ratio_margin_px = 0.0;  // the search radius alone: accepted
  const MatchMatrix m = GuidedMatch(f1, f2, Camera(), Rigid3d(), g1, g2, o);
  ASSERT_EQ(m.rows(), 1);
  EXPECT_EQ(m(0, 1), 0u);
}

TEST(GuidedMatching, UnrelatedFramesDoNotVerify) {
  std::mt19937_64 rng(9);
  const Scene scene = MakeScene(rng);
  const Scene other = MakeScene(rng);  // other descriptors everywhere
  std::vector<int> t1, t2;
  const Rigid3d w = WorldFromCamera(Eigen::Vector3d(3, 0, 0.9), 0.2, 0.0);
  const FrameFeatures f1 = Observe(scene, w, rng, true, &t1);
  const FrameFeatures f2 = Observe(other, w, rng, true, &t2);
  const KeypointGrid g1(f1.xy, 640, 480), g2(f2.xy, 640, 480);
  GuidedMatchingOptions o;
  o.radius_px = 40;
  const MatchMatrix m = GuidedMatch(f1, f2, Camera(), Rigid3d(), g1, g2, o);
  const PairVerification pv =
      VerifyPairWithDepth(f1, f2, Camera(), m, &g1, &g2, o, PairVerificationOptions());
  EXPECT_FALSE(pv.success) << pv.inlier_matches.rows() << " inliers";
}

TEST(GuidedMatching, BoundedDistanceIsExactBelowItsBound) {
  std::mt19937_64 rng(3);
  std::uniform_int_distribution<int> u(0, 255);
  for (int trial = 0; trial < 200; ++trial) {
    uint8_t a[128], b[128];
    for (int i = 0; i < 128; ++i) {
      a[i] = static_cast<uint8_t>(u(rng));
      b[i] = static_cast<uint8_t>(u(rng));
    }
    const int exact = DescriptorDistanceSquared(a, b);
    EXPECT_EQ(DescriptorDistanceSquaredBounded(a, b, exact + 1), exact);
    EXPECT_GE(DescriptorDistanceSquaredBounded(a, b, exact / 2), exact / 2);
  }
}

TEST(GuidedMatching, OptionsAreChecked) {
  GuidedMatchingOptions o;
  o.max_ratio = 1.5;
  EXPECT_THROW(o.Check(), std::invalid_argument);
  PairVerificationOptions v;
  v.min_num_inliers = 3;
  EXPECT_THROW(v.Check(), std::invalid_argument);
  FrameFeatures f;
  f.xy.resize(3);
  EXPECT_THROW(f.Check(), std::invalid_argument);
}

// --- odometry -------------------------------------------------------------

struct Sequence {
  std::vector<Rigid3d> truth;
  std::vector<FrameFeatures> frames;
};

Sequence MakeSequence(int frames_per_pass, uint64_t seed,
                      const std::vector<int>& no_depth = {}) {
  std::mt19937_64 rng(seed);
  const Scene scene = MakeScene(rng);
  Sequence s;
  s.truth = TwoPassTrajectory(frames_per_pass, rng);
  for (size_t i = 0; i < s.truth.size(); ++i) {
    const bool depth = std::find(no_depth.begin(), no_depth.end(),
                                 static_cast<int>(i)) == no_depth.end();
    std::vector<int> t;
    s.frames.push_back(Observe(scene, s.truth[i], rng, depth, &t));
  }
  return s;
}

// Largest position error and rotation error of the odometry against the
// truth, both expressed relative to the first frame.
void TrajectoryError(const Sequence& s, const std::vector<OdometryFrame>& odo,
                     double* max_pos_m, double* max_rot_deg) {
  *max_pos_m = 0;
  *max_rot_deg = 0;
  const Rigid3d first_inv = s.truth[0].Inverse();
  for (size_t i = 0; i < odo.size(); ++i) {
    ASSERT_TRUE(odo[i].world_from_cam.has_value()) << "frame " << i;
    const Rigid3d truth = first_inv * s.truth[i];
    *max_pos_m = std::max(*max_pos_m,
                          (odo[i].world_from_cam->translation - truth.translation).norm());
    *max_rot_deg = std::max(*max_rot_deg, RotationErrorDeg(*odo[i].world_from_cam, truth));
  }
}

TEST(RgbdOdometry, TwoPassSideWithinTheNoiseBound) {
  const Sequence s = MakeSequence(60, 11);
  const std::vector<OdometryFrame> odo =
      RunRgbdOdometry(s.frames, Camera(), RgbdOdometryOptions());
  // The stick is raised 20 cm per frame between the passes: constant
  // velocity mispredicts those few frames, which are relocalised instead.
  int tracked = 0;
  for (const OdometryFrame& f : odo) tracked += f.path == OdometryPath::kTracked;
  EXPECT_GE(tracked, static_cast<int>(odo.size()) - 1 - 6);
  double pos = 0, rot = 0;
  TrajectoryError(s, odo, &pos, &rot);
  std::cout << "odometry: max position error " << pos * 1000 << " mm, rotation "
            << rot << " deg over " << odo.size() << " frames" << std::endl;
  // Per frame ~800 points with 4-7 mm depth noise and 0.3 px: the step is
  // known to a fraction of a millimetre; over 126 frames the random walk
  // stays within a few millimetres. 1.5 cm and 0.3 degrees are wide bounds
  // that still catch a biased step (1 mm per frame would be 12.6 cm).
  EXPECT_LT(pos, 0.015);
  EXPECT_LT(rot, 0.3);
}

TEST(RgbdOdometry, AStretchWithoutDepthIsPlacedFromTheFrameBeforeIt) {
  const std::vector<int> no_depth = {20, 21, 22, 23};
  const Sequence s = MakeSequence(40, 12, no_depth);
  const std::vector<OdometryFrame> odo =
      RunRgbdOdometry(s.frames, Camera(), RgbdOdometryOptions());
  for (const int i : no_depth) {
    ASSERT_TRUE(odo[i].world_from_cam.has_value()) << "frame " << i;
    EXPECT_EQ(odo[i].reference, 19) << "frame " << i;
  }
  double pos = 0, rot = 0;
  TrajectoryError(s, odo, &pos, &rot);
  EXPECT_LT(pos, 0.015);
  EXPECT_LT(rot, 0.3);
}

TEST(RgbdOdometry, AFrameOfAnotherSceneIsUnplacedAndTheNextIsTrackedAgain) {
  Sequence s = MakeSequence(30, 13);
  std::mt19937_64 rng(99);
  const Scene other = MakeScene(rng);
  std::vector<int> t;
  s.frames[15] = Observe(other, s.truth[15], rng, true, &t);
  const std::vector<OdometryFrame> odo =
      RunRgbdOdometry(s.frames, Camera(), RgbdOdometryOptions());
  EXPECT_EQ(odo[15].path, OdometryPath::kUnplaced);
  EXPECT_FALSE(odo[15].world_from_cam.has_value());
  ASSERT_TRUE(odo[16].world_from_cam.has_value());
  EXPECT_EQ(odo[16].reference, 14);
  const Rigid3d truth = s.truth[0].Inverse() * s.truth[16];
  EXPECT_LT((odo[16].world_from_cam->translation - truth.translation).norm(), 0.01);
}

// --- pair selection -------------------------------------------------------

TEST(PairSelection, KnownTrajectoryNoOverlappingPairMissedNoFarPairKept) {
  std::mt19937_64 rng(21);
  const std::vector<Rigid3d> poses = TwoPassTrajectory(60, rng);
  const int n = static_cast<int>(poses.size());
  std::vector<std::optional<Rigid3d>> opt(poses.begin(), poses.end());
  std::vector<CoarseDepth> depth;
  for (const Rigid3d& p : poses) depth.push_back(RenderCoarse(p, 8));
  PairSelectionOptions o;
  const std::vector<SelectedPair> pairs = SelectPairs(opt, depth, Camera(), o);
  std::set<std::pair<int, int>> kept;
  std::vector<int> loop_pairs_of(n, 0);
  for (const SelectedPair& p : pairs) {
    ASSERT_LT(p.i, p.j);
    EXPECT_TRUE(kept.insert({p.i, p.j}).second) << "duplicate pair";
    // No far pair: every kept pair overlaps by min_overlap both ways (a pair
    // far apart in time, the other pass, by far_min_overlap).
    const double bound =
        p.j - p.i >= o.far_min_offset ? o.far_min_overlap : o.min_overlap;
    EXPECT_GE(DirectedOverlap(depth[p.i], poses[p.i], depth[p.j], poses[p.j],
                              Camera(), o), bound);
    EXPECT_GE(DirectedOverlap(depth[p.j], poses[p.j], depth[p.i], poses[p.i],
                              Camera(), o), bound);
    if (!p.sequential) {
      ++loop_pairs_of[p.i];
      ++loop_pairs_of[p.j];
    }
  }
  // No overlapping pair missed: every consecutive pair is kept, and every
  // frame that overlaps a frame of the other pass by twice min_overlap has a
  // non-sequential pair.
  for (int i = 0; i + 1 < n; ++i) EXPECT_TRUE(kept.count({i, i + 1})) << i;
  int frames_with_cross = 0;
  for (int i = 0; i < n; ++i) {
    bool strong = false;
    for (int j = 0; j < n && !strong; ++j) {
      if (std::abs(i - j) <= 32) continue;
      strong = std::min(DirectedOverlap(depth[i], poses[i], depth[j], poses[j], Camera(), o),
                        DirectedOverlap(depth[j], poses[j], depth[i], poses[i], Camera(), o)) >= 2 * o.min_overlap;
    }
    if (!strong) continue;
    ++frames_with_cross;
    EXPECT_GT(loop_pairs_of[i], 0) << "frame " << i;
  }
  EXPECT_GT(frames_with_cross, 20);
  // Bounded work: at most |offsets| + num_loop_pairs pairs per frame.
  EXPECT_LE(pairs.size(), static_cast<size_t>(n) *
                              (o.sequential_offsets.size() + o.num_loop_pairs +
                               o.num_far_pairs));
  std::cout << "pairs: " << pairs.size() << " for " << n << " frames, "
            << frames_with_cross << " frames with a strong cross-pass partner"
            << std::endl;
}

TEST(PairSelection, UnplacedFramesGetNoPairs) {
  std::mt19937_64 rng(22);
  const std::vector<Rigid3d> poses = TwoPassTrajectory(20, rng);
  std::vector<std::optional<Rigid3d>> opt(poses.begin(), poses.end());
  opt[5].reset();
  std::vector<CoarseDepth> depth;
  for (const Rigid3d& p : poses) depth.push_back(RenderCoarse(p, 8));
  for (const SelectedPair& p : SelectPairs(opt, depth, Camera(), PairSelectionOptions())) {
    EXPECT_NE(p.i, 5);
    EXPECT_NE(p.j, 5);
  }
  PairSelectionOptions bad;
  bad.min_overlap = 0;
  EXPECT_THROW(bad.Check(), std::invalid_argument);
}

// --- the whole fast path ----------------------------------------------------

std::vector<RgbdSfmFrame> SfmFrames(const Sequence& s) {
  std::vector<RgbdSfmFrame> frames;
  for (size_t i = 0; i < s.frames.size(); ++i) {
    RgbdSfmFrame f;
    f.image_id = static_cast<image_t>(i + 1);
    f.camera_id = 1;
    f.name = std::to_string(i) + ".png";
    f.features = s.frames[i];
    f.has_depth = s.frames[i].NumWithDepth() > 0;
    if (f.has_depth) f.coarse_depth = RenderCoarse(s.truth[i], 8);
    frames.push_back(std::move(f));
  }
  return frames;
}

TEST(RgbdSfm, VerifiedPairsCarryTheTrueRelativePose) {
  const Sequence s = MakeSequence(30, 31);
  const RgbdSfmResult r = RunRgbdSfm(SfmFrames(s), Camera(), RgbdSfmOptions());
  EXPECT_TRUE(r.usable);
  EXPECT_TRUE(r.unplaced.empty());
  ASSERT_GT(r.verified.size(), s.frames.size() * 3);
  int non_sequential = 0;
  for (const VerifiedImagePair& p : r.verified) {
    non_sequential += !p.sequential;
    ASSERT_TRUE(p.geometry.qvec && p.geometry.tvec && p.geometry.E && p.geometry.F);
    EXPECT_EQ(p.geometry.config, static_cast<int>(TwoViewConfig::kCalibrated));
    const Rigid3d truth = s.truth[p.j].Inverse() * s.truth[p.i];
    const Eigen::Quaterniond q((*p.geometry.qvec)[0], (*p.geometry.qvec)[1],
                               (*p.geometry.qvec)[2], (*p.geometry.qvec)[3]);
    // Pairs a few frames apart: within 0.1 degrees. A pair 1 m or more apart
    // shares a strip at the edge of both views (22-34 % overlap, 230-400
    // points), where its rotation trades against its translation: measured
    // 0.34-0.38 degrees on the worst of them (not derived from the noise;
    // 0.5 degrees is 2.7 px at the image edge, under the 3 px inlier bound,
    // so the inlier sets stay right). Only the inliers of these geometries
    // reach COLMAP: point_triangulator keeps the odometry's poses.
    // Far pairs of the other pass share 8-20 % of the view: there the
    // rotation is coupled with the translation more still (measured up to
    // 0.82 degrees at 10 % overlap, 121 inliers); they are held to 1.5.
    EXPECT_LT(q.angularDistance(truth.rotation) * 180 / M_PI,
              p.j - p.i <= 4 ? 0.1 : (p.overlap >= 0.2 ? 0.5 : 1.5))
        << p.i << "-" << p.j << " inliers " << p.geometry.inlier_matches.rows()
        << " matches " << p.matches.rows() << " overlap " << p.overlap;
    EXPECT_NEAR(p.geometry.tvec->norm(), 1.0, 1e-9);
    EXPECT_GT(p.geometry.tvec->dot(truth.translation.normalized()), 0.99)
        << p.i << "-" << p.j;
    EXPECT_GE(p.geometry.inlier_matches.rows(), 20);
  }
  EXPECT_GT(non_sequential, 10);  // the two passes are tied together
}

TEST(RgbdSfm, ASideWithoutDepthIsNotUsable) {
  std::vector<int> all;
  for (int i = 0; i < 20; ++i) all.push_back(i);
  const Sequence s = MakeSequence(7, 32, all);  // 20 frames, none with depth
  const RgbdSfmResult r = RunRgbdSfm(SfmFrames(s), Camera(), RgbdSfmOptions());
  EXPECT_FALSE(r.usable);
  EXPECT_EQ(r.unplaced.size(), s.frames.size());
}

TEST(RgbdSfm, AnUnplacedFrameIsReportedAndTriedWithItsNeighbours) {
  Sequence s = MakeSequence(15, 33);
  // Frame 10 sees another scene (a hand in front of the lens): neither
  // tracking nor relocalisation places it, and its fallback pairs with its
  // neighbours find no fundamental matrix either.
  std::mt19937_64 rng(5);
  const Scene other = MakeScene(rng);
  std::vector<int> t;
  s.frames[10] = Observe(other, s.truth[10], rng, true, &t);
  const RgbdSfmResult r = RunRgbdSfm(SfmFrames(s), Camera(), RgbdSfmOptions());
  ASSERT_EQ(r.unplaced.size(), 1u);
  EXPECT_EQ(r.unplaced[0], 10);
  EXPECT_EQ(r.num_fallback_pairs_tried, 6);
  EXPECT_TRUE(r.usable);
  for (const VerifiedImagePair& p : r.verified) {
    EXPECT_NE(p.i, 10);
    EXPECT_NE(p.j, 10);
  }
}

}  // namespace
}  // namespace treemorph
