#include "semantic/tsdf.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <random>
#include <vector>

#include "tests/synthetic_depth.h"
#include "tests/test_support.h"

namespace treemorph {
namespace {

using test::AnalyticScene;
using test::CameraAt;

// A tilted plane 1.8-2.2 m away, a sphere and a vertical trunk-like cylinder
// in front of it.
AnalyticScene TestScene() {
  AnalyticScene s;
  s.planes.push_back({Eigen::Vector3d(0, 0, 2.0),
                      Eigen::Vector3d(0.2, -0.1, -1).normalized()});
  s.spheres.push_back({Eigen::Vector3d(0.35, -0.1, 1.3), 0.15});
  s.cylinders.push_back(
      {Eigen::Vector3d(-0.15, 0, 1.0), Eigen::Vector3d::UnitY(), 0.05});
  return s;
}

std::vector<Rigid3d> SequencePoses(int n) {
  std::vector<Rigid3d> poses;
  for (int i = 0; i < n; ++i) {
    const double x = -0.1 + 0.2 * i / std::max(1, n - 1);
    poses.push_back(
        CameraAt(Eigen::Vector3d(x, 0.01 * (i % 3), 0), 0.02 * std::sin(i)));
  }
  return poses;
}

struct Errors {
  double mean_abs = 0;
  double p95 = 0;
  double coverage = 0;  // share of true pixels with a ray-cast depth
};

// Compares at pixels whose 5x5 neighbourhood has no depth jump (> 5 cm),
// i.e. away from silhouettes where a voxel-size offset is expected.
Errors Compare(const cv::Mat& cast, const cv::Mat& truth) {
  std::vector<double> err;
  size_t num_true = 0, num_cast = 0;
  for (int v = 2; v + 2 < truth.rows; ++v) {
    for (int u = 2; u + 2 < truth.cols; ++u) {
      const float z = truth.at<float>(v, u);
      if (!(z > 0.1 && z < 3.0)) continue;
      bool smooth = true;
      for (int dv = -2; dv <= 2 && smooth; ++dv) {
        for (int du = -2; du <= 2 && smooth; ++du) {
          smooth = std::abs(truth.at<float>(v + dv, u + du) - z) < 0.05f;
        }
      }
      if (!smooth) continue;
      ++num_true;
      const float c = cast.at<float>(v, u);
      if (c > 0) {
        ++num_cast;
        err.push_back(std::abs(c - z));
      }
    }
  }
  Errors e;
  if (err.empty()) return e;
  double sum = 0;
  for (double x : err) sum += x;
  e.mean_abs = sum / err.size();
  std::sort(err.begin(), err.end());
  e.p95 = err[static_cast<size_t>(0.95 * (err.size() - 1))];
  e.coverage = static_cast<double>(num_cast) / num_true;
  return e;
}

TEST(TsdfOptions, CheckNamesTheBadField) {
  auto expect_bad = [](TsdfOptions o, const char* field) {
    test::ExpectInvalidArgumentNaming([&] { o.Check(); }, field);
  };
  TsdfOptions o;
  EXPECT_NO_THROW(o.Check());
  o = {};
  o.voxel_size_m = 0;
  expect_bad(o, "voxel_size_m");
  o = {};
  o.truncation_voxels = 0.5;
  expect_bad(o, "truncation_voxels");
  o = {};
  o.min_depth_m = -1;
  expect_bad(o, "min_depth_m");
  o = {};
  o.max_depth_m = 0.05;
  expect_bad(o, "max_depth_m");
  o = {};
  o.max_weight = 0;
  expect_bad(o, "max_weight");
  o = {};
  o.carving_weight = 2;
  expect_bad(o, "carving_weight");
  o = {};
  o.num_threads = 0;
  expect_bad(o, "num_threads");
}

TEST(TsdfVolume, RejectsDepthOfWrongSizeOrType) {
  const CameraIntrinsics camera = test::TestCamera(64, 48);
  const CameraRays rays(camera);
  TsdfVolume volume{TsdfOptions()};
  EXPECT_THROW(
      volume.Integrate(cv::Mat(48, 63, CV_32F, cv::Scalar(1)), rays, Rigid3d()),
      std::invalid_argument);
  EXPECT_THROW(
      volume.Integrate(cv::Mat(48, 64, CV_16U, cv::Scalar(1)), rays, Rigid3d()),
      std::invalid_argument);
}

// One exact fronto-parallel plane: the ray cast is exact up to the
// interpolation of a linear function (zero error in theory).
TEST(TsdfVolume, ExactPlaneRayCastsToThePlane) {
  const CameraIntrinsics camera = test::TestCamera(160, 120);
  const CameraRays rays(camera);
  AnalyticScene scene;
  scene.planes.push_back(
      {Eigen::Vector3d(0, 0, 1.234), Eigen::Vector3d(0, 0, -1)});
  cv::Mat depth;
  scene.Render(camera, Rigid3d(), &depth);
  TsdfVolume volume{TsdfOptions()};
  volume.Integrate(depth, rays, Rigid3d());
  const cv::Mat cast = volume.RayCast(rays, Rigid3d());
  const Errors e = Compare(cast, depth);
  EXPECT_GT(e.coverage, 0.99);
  EXPECT_LT(e.mean_abs, 1e-4);
  float value = 0;
  ASSERT_TRUE(volume.Interpolate(Eigen::Vector3d(0, 0, 1.234 - 0.02), &value));
  EXPECT_NEAR(value, 0.5, 1e-3);  // 2 cm in front, truncation 4 cm
}

// Ten noisy depth maps (sigma 3 mm) of a plane, a sphere and a cylinder,
// ray-cast into a pose between them. The fused surface averages the noise of
// ~10 observations (sigma / sqrt(10) = 1 mm) and adds an interpolation error
// of a fraction of a voxel on the curved surfaces.
TEST(TsdfVolume, NoisyFramesRayCastToTheTrueSurface) {
  const CameraIntrinsics camera = test::TestCamera();
  const CameraRays rays(camera);
  const AnalyticScene scene = TestScene();
  const std::vector<Rigid3d> poses = SequencePoses(10);
  std::mt19937 rng(7);
  const double sigma = 0.003;
  std::vector<cv::Mat> depths(poses.size());
  std::vector<TsdfFrame> frames;
  for (size_t i = 0; i < poses.size(); ++i) {
    scene.Render(camera, poses[i], &depths[i]);
    test::AddDepthNoise(sigma, &rng, &depths[i]);
    frames.push_back({&depths[i], poses[i]});
  }
  TsdfOptions options;
  TsdfVolume volume(options);
  volume.IntegrateFrames(frames, rays);
  const Rigid3d query = CameraAt(Eigen::Vector3d(0.013, 0.004, 0.0), 0.01);
  const cv::Mat cast = volume.RayCast(rays, query);
  cv::Mat truth;
  scene.Render(camera, query, &truth);
  const Errors e = Compare(cast, truth);
  std::printf(
      "TSDF noisy scene: mean |err| %.2f mm, p95 %.2f mm, coverage %.3f, "
      "blocks %zu\n",
      1e3 * e.mean_abs, 1e3 * e.p95, e.coverage, volume.num_blocks());
  const double vs = options.voxel_size_m;
  const double fused_sigma = sigma / std::sqrt(10.0);
  EXPECT_GT(e.coverage, 0.97);
  EXPECT_LT(e.mean_abs, 0.1 * vs + 2 * fused_sigma);
  EXPECT_LT(e.p95, 0.25 * vs + 4 * fused_sigma);
}

// A patch seen by one frame only, floating in front of the plane, is carved
// away by the other frames that see the plane through it.
TEST(TsdfVolume, FreeSpaceCarvingRemovesASurfaceSeenByOneFrame) {
  const CameraIntrinsics camera = test::TestCamera(320, 240);
  const CameraRays rays(camera);
  AnalyticScene scene;
  scene.planes.push_back(
      {Eigen::Vector3d(0, 0, 2.0), Eigen::Vector3d(0, 0, -1)});
  const std::vector<Rigid3d> poses = SequencePoses(10);
  std::vector<cv::Mat> depths(poses.size());
  std::vector<TsdfFrame> frames;
  for (size_t i = 0; i < poses.size(); ++i) {
    scene.Render(camera, poses[i], &depths[i]);
    frames.push_back({&depths[i], poses[i]});
  }
  // Frame 0: a 20x20 pixel blob at 1.2 m.
  depths[0](cv::Rect(150, 110, 20, 20)).setTo(1.2f);
  TsdfVolume volume{TsdfOptions()};
  volume.IntegrateFrames(frames, rays);
  const cv::Mat cast = volume.RayCast(rays, poses[0]);
  for (int v = 112; v < 128; ++v) {
    for (int u = 152; u < 168; ++u) {
      ASSERT_GT(cast.at<float>(v, u), 1.9f) << u << "," << v;
    }
  }
  // Without carving, the blob survives.
  TsdfOptions no_carving;
  no_carving.carving_weight = 0;
  TsdfVolume kept(no_carving);
  kept.IntegrateFrames(frames, rays);
  EXPECT_NEAR(kept.RayCast(rays, poses[0]).at<float>(120, 160), 1.2f, 0.01f);
}

// Performance: 10 frames at 640x480 (1 cm voxels, truncation 4 voxels) plus
// one ray cast, on 2 threads.
TEST(TsdfVolume, TenFramesVgaTiming) {
  const CameraIntrinsics camera = test::TestCamera();
  const CameraRays rays(camera);
  const AnalyticScene scene = TestScene();
  const std::vector<Rigid3d> poses = SequencePoses(10);
  std::vector<cv::Mat> depths(poses.size());
  std::vector<TsdfFrame> frames;
  std::mt19937 rng(3);
  for (size_t i = 0; i < poses.size(); ++i) {
    scene.Render(camera, poses[i], &depths[i]);
    test::AddDepthNoise(0.003, &rng, &depths[i]);
    frames.push_back({&depths[i], poses[i]});
  }
  TsdfOptions options;
  options.num_threads = 2;
  const auto start = std::chrono::steady_clock::now();
  const std::clock_t cpu_start = std::clock();
  TsdfVolume volume(options);
  volume.IntegrateFrames(frames, rays);
  const cv::Mat cast = volume.RayCast(rays, poses[5]);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  const double cpu_seconds =
      static_cast<double>(std::clock() - cpu_start) / CLOCKS_PER_SEC;
  // On a shared machine the wall time includes waiting for a core; the CPU
  // time (both threads) is the cost.
  std::printf(
      "TSDF 10 frames 640x480 + ray cast: %.3f s wall, %.3f s CPU "
      "(%zu blocks)\n",
      seconds, cpu_seconds, volume.num_blocks());
  EXPECT_GT(cv::countNonZero(cast > 0), 0.9 * cast.total());
  // Target ~1 s per frame on 2 cores, i.e. ~2 s CPU; bound with margin.
  EXPECT_LT(cpu_seconds, 4.0);
}

}  // namespace
}  // namespace treemorph
