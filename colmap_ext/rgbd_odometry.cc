#include "colmap_ext/rgbd_odometry.h"

#include <cmath>
#include <memory>
#include <stdexcept>

#include "colmap_ext/row_dataset.h"

namespace treemorph {
namespace {

// cam_new_from_cam_ref from a verification of (ref, cur) in whichever
// direction has more depth, when it has enough inliers.
std::optional<Rigid3d> Verify(const FrameFeatures& ref, const FrameFeatures& cur,
                              const CameraIntrinsics& camera,
                              const MatchMatrix& matches_ref_cur,
                              const KeypointGrid& grid_ref,
                              const KeypointGrid& grid_cur,
                              const RgbdOdometryOptions& o, int* num_inliers) {
  const PairVerification v =
      VerifyPairEitherWay(ref, cur, camera, matches_ref_cur, grid_ref, grid_cur,
                          o.matching, o.verification);
  *num_inliers = static_cast<int>(v.inlier_matches.rows());
  if (!v.success || *num_inliers < o.min_num_inliers) return std::nullopt;
  return v.cam2_from_cam1;
}

// The window refinement of frame `cur`'s pose (world_from_cur, updated).
void RefineInWindow(const std::vector<FrameFeatures>& frames,
                    const std::vector<std::unique_ptr<KeypointGrid>>& grids,
                    const std::vector<OdometryFrame>& out,
                    const std::vector<int>& placed, int cur,
                    const CameraIntrinsics& camera,
                    const RgbdOdometryOptions& o, OdometryFrame* result) {
  Rigid3d world_from_cur = *result->world_from_cam;
  std::vector<Eigen::Vector3d> world_points;
  std::vector<Eigen::Vector2d> normalised;
  std::vector<Eigen::Vector2d> pixels;
  GuidedMatchingOptions tight = o.matching;
  tight.radius_px = o.refine_radius_px;
  for (const int off : o.window_offsets) {
    if (off < 1 || off > static_cast<int>(placed.size())) continue;
    const int j = placed[placed.size() - off];
    const Rigid3d world_from_j = *out[j].world_from_cam;
    const Rigid3d cur_from_j = world_from_cur.Inverse() * world_from_j;
    const MatchMatrix m = GuidedMatch(frames[j], frames[cur], camera, cur_from_j,
                                      *grids[j], *grids[cur], tight);
    for (Eigen::Index r = 0; r < m.rows(); ++r) {
      const int kj = m(r, 0), kc = m(r, 1);
      if (!(frames[j].depth[kj] > 0)) continue;
      world_points.push_back(
          world_from_j *
          BackProjectDepthPixel(camera, frames[j].xy[kj], frames[j].depth[kj]));
      pixels.push_back(frames[cur].xy[kc]);
      normalised.push_back(camera.CameraFromImage(frames[cur].xy[kc]));
    }
  }
  if (static_cast<int>(world_points.size()) < o.min_num_inliers) return;
  // Two rounds of gate + LM from the current pose.
  Rigid3d cur_from_world = world_from_cur.Inverse();
  int used = 0;
  double rms = 0;
  for (int round = 0; round < 2; ++round) {
    const double gate = o.verification.max_error_px * (round == 0 ? 2.0 : 1.0);
    std::vector<Eigen::Vector3d> obj;
    std::vector<Eigen::Vector2d> img;
    double sum_sq = 0;
    for (size_t k = 0; k < world_points.size(); ++k) {
      Eigen::Vector2d uv;
      if (!camera.ImageFromCamera(cur_from_world * world_points[k], &uv)) {
        continue;
      }
      const double e = (uv - pixels[k]).norm();
      if (e > gate) continue;
      sum_sq += e * e;
      obj.push_back(world_points[k]);
      img.push_back(normalised[k]);
    }
    if (static_cast<int>(obj.size()) < o.min_num_inliers) return;
    cur_from_world = RefinePoseLM(obj, img, cur_from_world);
    used = static_cast<int>(obj.size());
    rms = std::sqrt(sum_sq / used);
  }
  result->world_from_cam = cur_from_world.Inverse();
  result->num_window_points = used;
  result->window_rms_px = rms;
}

}  // namespace

void RgbdOdometryOptions::Check() const {
  if (!(track_radius_px > 0) || !(refine_radius_px > 0)) {
    throw std::invalid_argument(
        "RgbdOdometryOptions: track_radius_px and refine_radius_px must be > 0");
  }
  for (const int off : window_offsets) {
    if (off < 1) {
      throw std::invalid_argument(
          "RgbdOdometryOptions.window_offsets must be >= 1");
    }
  }
  if (min_num_inliers < 6) {
    throw std::invalid_argument(
        "RgbdOdometryOptions.min_num_inliers must be >= 6");
  }
  matching.Check();
  verification.Check();
}

const char* OdometryPathName(OdometryPath path) {
  switch (path) {
    case OdometryPath::kFirst:
      return "first";
    case OdometryPath::kTracked:
      return "tracked";
    case OdometryPath::kRelocalised:
      return "relocalised";
    case OdometryPath::kUnplaced:
      return "unplaced";
  }
  return "unknown";
}

std::vector<OdometryFrame> RunRgbdOdometry(
    const std::vector<FrameFeatures>& frames, const CameraIntrinsics& camera,
    const RgbdOdometryOptions& options) {
  options.Check();
  for (const FrameFeatures& f : frames) f.Check();
  const int n = static_cast<int>(frames.size());
  std::vector<std::unique_ptr<KeypointGrid>> grids(n);
  for (int i = 0; i < n; ++i) {
    grids[i] = std::make_unique<KeypointGrid>(frames[i].xy, camera.width,
                                              camera.height);
  }
  std::vector<OdometryFrame> out(n);
  std::vector<int> placed;  // indices of placed frames, in order
  for (int i = 0; i < n; ++i) {
    OdometryFrame& f = out[i];
    if (placed.empty()) {
      // The first frame with enough depth to be built on defines the world.
      if (frames[i].NumWithDepth() >= options.min_num_inliers) {
        f.path = OdometryPath::kFirst;
        f.world_from_cam = Rigid3d();
        placed.push_back(i);
      }
      continue;
    }
    // Constant velocity: the last step between placed frames, repeated once
    // per frame since.
    const int last = placed.back();
    Rigid3d world_from_pred = *out[last].world_from_cam;
    if (placed.size() >= 2) {
      const int q = placed[placed.size() - 2];
      const Rigid3d q_from_last =
          out[q].world_from_cam->Inverse() * *out[last].world_from_cam;
      const int steps = std::max(1, (i - last) / std::max(1, last - q));
      for (int s = 0; s < steps; ++s) world_from_pred = world_from_pred * q_from_last;
    }
    // The reference: the last placed frame with depth to build on (a stretch
    // without depth is placed from the frame before it), else the last.
    int r = last;
    for (auto it = placed.rbegin(); it != placed.rend(); ++it) {
      if (frames[*it].NumWithDepth() >= options.min_num_inliers) {
        r = *it;
        break;
      }
    }
    const Rigid3d world_from_r = *out[r].world_from_cam;
    const Rigid3d r_from_pred = world_from_r.Inverse() * world_from_pred;
    GuidedMatchingOptions wide = options.matching;
    wide.radius_px = options.track_radius_px;
    const MatchMatrix m = GuidedMatch(frames[r], frames[i], camera,
                                      r_from_pred.Inverse(), *grids[r],
                                      *grids[i], wide);
    int inliers = 0;
    std::optional<Rigid3d> i_from_r = Verify(frames[r], frames[i], camera, m,
                                             *grids[r], *grids[i], options,
                                             &inliers);
    OdometryPath path = OdometryPath::kTracked;
    if (!i_from_r && options.relocalise_exhaustively) {
      const MatchMatrix all = ExhaustiveMatch(frames[r], frames[i], options.matching);
      i_from_r = Verify(frames[r], frames[i], camera, all, *grids[r], *grids[i],
                        options, &inliers);
      path = OdometryPath::kRelocalised;
    }
    f.reference = r;
    f.num_inliers = inliers;
    if (!i_from_r) {
      f.path = OdometryPath::kUnplaced;
      continue;
    }
    f.path = path;
    f.world_from_cam = world_from_r * i_from_r->Inverse();
    RefineInWindow(frames, grids, out, placed, i, camera, options, &f);
    placed.push_back(i);
  }
  return out;
}

}  // namespace treemorph
