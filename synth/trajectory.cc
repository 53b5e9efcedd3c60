#include "synth/trajectory.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "synth/noise.h"

namespace treemorph::synth {
namespace {

using Vec3 = Eigen::Vector3d;

// Smooth hand-held wobble: per channel a sum of three sines.
class Wobble {
 public:
  Wobble(uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(0, 1);
    for (int c = 0; c < 6; ++c) {
      for (int k = 0; k < 3; ++k) {
        freq_[c][k] = (k == 0   ? 0.17
                       : k == 1 ? 0.45
                                : 1.1) *
                      (0.8 + 0.4 * u(rng));
        phase_[c][k] = 2 * M_PI * u(rng);
        amp_[c][k] = (k == 0 ? 0.6 : k == 1 ? 0.3 : 0.12);
      }
    }
  }
  // Channel value in about [-1, 1].
  double operator()(int c, double t) const {
    double v = 0;
    for (int k = 0; k < 3; ++k)
      v += amp_[c][k] * std::sin(2 * M_PI * freq_[c][k] * t + phase_[c][k]);
    return v;
  }

 private:
  double freq_[6][3], phase_[6][3], amp_[6][3];
};

double Smooth(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * (3 - 2 * u);
}

// Pose from a camera centre, a horizontal viewing direction (yaw, from +x),
// a pitch (positive = up) and a roll.
Rigid3d LookPose(const Vec3& center, double yaw, double pitch, double roll) {
  const Vec3 h(std::cos(yaw), std::sin(yaw), 0);
  const Vec3 f =
      (std::cos(pitch) * h + std::sin(pitch) * Vec3::UnitZ()).normalized();
  Vec3 right = f.cross(Vec3::UnitZ()).normalized();
  Vec3 down = f.cross(right).normalized();
  const Vec3 r2 = std::cos(roll) * right + std::sin(roll) * down;
  const Vec3 d2 = -std::sin(roll) * right + std::cos(roll) * down;
  Eigen::Matrix3d R;
  R.col(0) = r2;
  R.col(1) = d2;
  R.col(2) = f;
  return Rigid3d(Eigen::Quaterniond(R).normalized(), center);
}

struct PathPoint {
  double x, dist, height, tilt_deg, yaw;  // yaw of the viewing direction
  PassKind pass;
};

CameraSample MakeSample(const Scene& scene, const Wobble& wob,
                        const PathPoint& p, double side_sign, double t) {
  const CaptureConfig& c = scene.config.capture;
  const double a = c.wobble_angle_deg * M_PI / 180, s = c.wobble_position_m;
  const double x = p.x + s * wob(0, t);
  const double y = side_sign * (p.dist + s * wob(1, t));
  const double z = scene.ground.Height(x, y) + p.height + s * wob(2, t);
  CameraSample out;
  out.world_from_camera =
      LookPose(Vec3(x, y, z), p.yaw + a * wob(3, t),
               -p.tilt_deg * M_PI / 180 + a * wob(4, t), 0.7 * a * wob(5, t));
  out.time_s = t;
  out.pass = p.pass;
  return out;
}

// Range from the first to the last captured tree when `skip_start` and
// `skip_end` trees are left out beyond the ROI.
void RangeSkipping(const Scene& scene, int skip_start, int skip_end, double* x0,
                   double* x1) {
  const CaptureConfig& c = scene.config.capture;
  const int roi = c.roi_hidden_trees;
  const int n = static_cast<int>(scene.trees.size());
  const double a = scene.trees[roi + skip_start].axis_ground_point.x();
  const double b = scene.trees[n - 1 - roi - skip_end].axis_ground_point.x();
  *x0 = a - (roi > 0 || skip_start > 0 ? 0.3 : c.start_margin_m);
  *x1 = b + (roi > 0 || skip_end > 0 ? 0.3 : c.start_margin_m);
}

void SideSkips(const CaptureConfig& c, int side_sign, int* start, int* end) {
  *start = side_sign > 0 ? c.front_skip_start_trees : c.back_skip_start_trees;
  *end = side_sign > 0 ? c.front_skip_end_trees : c.back_skip_end_trees;
}

}  // namespace

void CapturedRange(const Scene& scene, int side_sign, double* x0, double* x1) {
  int start, end;
  SideSkips(scene.config.capture, side_sign, &start, &end);
  RangeSkipping(scene, start, end, x0, x1);
}

int SideFrameCount(const Scene& scene, int side_sign) {
  const CaptureConfig& c = scene.config.capture;
  int start, end;
  SideSkips(c, side_sign, &start, &end);
  if (start == 0 && end == 0) return c.frames_per_side;
  double a, b, full_a, full_b;
  RangeSkipping(scene, start, end, &a, &b);
  RangeSkipping(scene, 0, 0, &full_a, &full_b);
  return std::max(4, static_cast<int>(std::lround(c.frames_per_side * (b - a) /
                                                  (full_b - full_a))));
}

std::vector<CameraSample> MakeSideTrajectory(const Scene& scene,
                                             int side_sign) {
  const CaptureConfig& c = scene.config.capture;
  const Wobble wob(
      Hash(static_cast<uint64_t>(scene.config.seed), 0x7A11 + side_sign));
  double xa, xb;
  CapturedRange(scene, side_sign, &xa, &xb);
  if (side_sign < 0)
    std::swap(xa, xb);  // the back side is walked the other way
  const int n = SideFrameCount(scene, side_sign);
  int n_high = 0, n_trans = 0;
  if (c.high_pass) {
    n_high =
        std::max(2, static_cast<int>(std::lround(n * c.high_pass_fraction)));
    n_trans =
        std::max(3, static_cast<int>(std::lround(n * c.transition_fraction)));
  }
  const int n_low = n - n_high - n_trans;
  const double low_tilt = c.view == "tilted" ? c.tilt_deg : 0.0;
  const double yaw = side_sign > 0 ? -M_PI / 2 : M_PI / 2;
  std::vector<CameraSample> out;
  for (int k = 0; k < n; ++k) {
    const double t = k / c.fps;
    PathPoint p;
    p.dist = c.camera_distance_m;
    p.yaw = yaw;
    if (k < n_low) {
      const double u = n_low > 1 ? static_cast<double>(k) / (n_low - 1) : 0;
      const double e = 0.85 * u + 0.15 * Smooth(u);
      p.x = xa + (xb - xa) * e;
      p.height = c.camera_height_m;
      p.tilt_deg = low_tilt;
      p.pass = PassKind::kLow;
    } else if (k < n_low + n_trans) {
      const double u = static_cast<double>(k - n_low + 1) / (n_trans + 1);
      const double e = Smooth(u);
      p.x = xb + 0.05 * std::sin(M_PI * u) * (xb > xa ? 1 : -1);
      p.height =
          c.camera_height_m + e * (c.high_pass_height_m - c.camera_height_m);
      p.tilt_deg = low_tilt + e * (c.high_pass_tilt_deg - low_tilt);
      p.pass = PassKind::kTransition;
    } else {
      const double u =
          n_high > 1 ? static_cast<double>(k - n_low - n_trans) / (n_high - 1)
                     : 0;
      const double e = 0.85 * u + 0.15 * Smooth(u);
      p.x = xb + (xa - xb) * e;
      p.height = c.high_pass_height_m;
      p.tilt_deg = c.high_pass_tilt_deg;
      p.pass = PassKind::kHigh;
    }
    out.push_back(MakeSample(scene, wob, p, side_sign, t));
  }
  return out;
}

std::vector<CameraSample> MakeLoopTrajectory(const Scene& scene) {
  const CaptureConfig& c = scene.config.capture;
  const Wobble wob(Hash(static_cast<uint64_t>(scene.config.seed), 0x100F));
  double xa, xb;
  CapturedRange(scene, 1, &xa, &xb);  // the same for both (no skips in a loop)
  const int n = 2 * c.frames_per_side;
  const double d = c.camera_distance_m;
  const double turn_len = M_PI * d;
  const double walk = xb - xa;
  const double total = 2 * walk + turn_len;
  const double tilt = c.view == "tilted" ? c.tilt_deg : 0.0;
  std::vector<CameraSample> out;
  for (int k = 0; k < n; ++k) {
    const double t = k / c.fps;
    const double sarc = total * k / (n - 1);
    PathPoint p;
    p.height = c.camera_height_m;
    p.tilt_deg = tilt;
    double sign = 1;
    if (sarc <= walk) {
      p.x = xa + sarc;
      p.dist = d;
      p.yaw = -M_PI / 2;
      p.pass = PassKind::kLow;
    } else if (sarc <= walk + turn_len) {
      // Around the row end: angle from +y (pi/2) down to -y (-pi/2), looking
      // at the turning centre (xb, 0).
      const double phi = M_PI / 2 - (sarc - walk) / d;
      const double x = xb + d * std::cos(phi), y = d * std::sin(phi);
      const double z = scene.ground.Height(x, y) + p.height;
      CameraSample s;
      const double a = c.wobble_angle_deg * M_PI / 180, w = c.wobble_position_m;
      s.world_from_camera = LookPose(
          Vec3(x + w * wob(0, t), y + w * wob(1, t), z + w * wob(2, t)),
          phi + M_PI + a * wob(3, t), -tilt * M_PI / 180 + a * wob(4, t),
          0.7 * a * wob(5, t));
      s.time_s = t;
      s.pass = PassKind::kTurn;
      out.push_back(s);
      continue;
    } else {
      p.x = xb - (sarc - walk - turn_len);
      p.dist = d;
      p.yaw = M_PI / 2;
      sign = -1;
      p.pass = PassKind::kLow;
    }
    out.push_back(MakeSample(scene, wob, p, sign, t));
  }
  return out;
}

}  // namespace treemorph::synth
