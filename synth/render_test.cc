#include "synth/render.h"

#include <gtest/gtest.h>

#include <cmath>

#include "synth/scene.h"
#include "synth/sensor.h"

namespace treemorph::synth {
namespace {

using Vec3 = Eigen::Vector3d;

// Distance along the ray c + t d (|d| = 1) to the infinite cylinder of
// radius r around the line through p with unit direction a (front hit).
bool RayCylinder(const Vec3& c, const Vec3& d, const Vec3& p, const Vec3& a,
                 double r, double* t) {
  const Vec3 w = c - p;
  const Vec3 dp = d - d.dot(a) * a, wp = w - w.dot(a) * a;
  const double qa = dp.squaredNorm(), qb = 2 * dp.dot(wp),
               qc = wp.squaredNorm() - r * r;
  const double disc = qb * qb - 4 * qa * qc;
  if (disc < 0) return false;
  *t = (-qb - std::sqrt(disc)) / (2 * qa);
  return true;
}

// A camera at `center` looking horizontally along `forward` (OpenCV axes:
// x right, y down, z forward).
Rigid3d LookHorizontally(const Vec3& center, const Vec3& forward) {
  const Vec3 f = Vec3(forward.x(), forward.y(), 0).normalized();
  const Vec3 right = f.cross(Vec3::UnitZ()).normalized();
  const Vec3 down = f.cross(right).normalized();
  Eigen::Matrix3d R;
  R.col(0) = right;
  R.col(1) = down;
  R.col(2) = f;
  return Rigid3d(Eigen::Quaterniond(R), center);
}

// Every stake of a staked default row, seen from 1 m at 0.45 m above its
// base (below the canopies, above the ground): the pixel on the stake's axis
// shows the stake, its noise-free depth is the analytic cylinder's within
// the 1 mm depth quantisation (plus < 0.3 mm for the 16-gon and the 2x2
// sub-depth average), and its colour is bamboo (yellowish tan: red > green
// > blue, also in the bluish sky light of a face turned from the sun).
TEST(SynthRender, StakeDepthIsTheAnalyticCylinders) {
  SynthConfig c = PresetConfig("default");
  c.scene.stake_probability = 1;
  c.scene.weed_density_per_m2 = 0;  // nothing between camera and stake
  c.scene.clutter_per_tree = 0;
  ApplyNoiseLevel("none", &c);
  const Scene scene = BuildScene(c);
  ASSERT_EQ(scene.stakes.size(), scene.trees.size());
  LightConfig light;
  light.shadows = false;
  const Lighting lighting = MakeLighting(light, 1);
  for (const Stake& k : scene.stakes) {
    SCOPED_TRACE(scene.trees[k.tree].id);
    const Tree& t = scene.trees[k.tree];
    const Vec3 target = k.base + 0.45 / k.axis.z() * k.axis;
    // Across-the-row stakes are seen from their own side (in front of the
    // trunk), along-the-row ones from the front (beside the trunk).
    Vec3 away = (target - t.AxisPoint((target.z() - t.base.z()) / t.axis.z()));
    away.z() = 0;
    const Vec3 n = std::abs(away.y()) > std::abs(away.x())
                       ? Vec3(0, away.y() > 0 ? 1 : -1, 0)
                       : Vec3::UnitY();
    PinholeView view;
    view.width = 320;
    view.height = 240;
    view.fx = view.fy = 300;
    view.cx = 160;
    view.cy = 120;
    view.world_from_camera = LookHorizontally(target + 1.0 * n, -n);
    const int S = c.sensor.supersample;
    const RenderResult r = RenderFrame(scene, view, 0.0, lighting, S, 2);
    // The optical axis goes through the target: pixel (160, 120).
    const int u = 160, v = 120;
    for (int j = 0; j < S; ++j) {
      for (int i = 0; i < S; ++i) {
        EXPECT_EQ(r.mesh[r.Index(u * S + i, v * S + j)], k.mesh);
      }
    }
    const cv::Mat depth = DepthFromRender(r, c.sensor, view.fx, 1);
    const double z_written =
        std::round(depth.at<float>(v, u) / c.sensor.depth_scale) *
        c.sensor.depth_scale;
    double hit;
    ASSERT_TRUE(RayCylinder(view.world_from_camera.translation, -n, k.base,
                            k.axis, k.radius, &hit));
    EXPECT_GT(hit, 1.0 - k.radius - 0.002);
    EXPECT_NEAR(z_written, hit, 0.5 * c.sensor.depth_scale + 0.0003);
    Eigen::Vector3f rgb = Eigen::Vector3f::Zero();
    for (int j = 0; j < S; ++j)
      for (int i = 0; i < S; ++i)
        rgb += r.radiance[r.Index(u * S + i, v * S + j)];
    EXPECT_GT(rgb.x(), rgb.y());
    EXPECT_GT(rgb.y(), 1.1f * rgb.z());
  }
}

}  // namespace
}  // namespace treemorph::synth
