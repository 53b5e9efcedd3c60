#include "colmap_ext/rgbd_sfm.h"

#include <algorithm>
#include <chrono>
#include <limits>
#include <memory>
#include <opencv2/calib3d.hpp>
#include <stdexcept>

#include "colmap_ext/error.h"
#include "colmap_ext/parallel.h"

namespace treemorph {
namespace {

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
      .count();
}

// The calibrated two-view geometry of a metric relative pose.
TwoViewGeometry CalibratedGeometry(const Rigid3d& cam2_from_cam1,
                                   const CameraIntrinsics& camera,
                                   const MatchMatrix& inliers) {
  TwoViewGeometry g;
  g.config = static_cast<int>(TwoViewConfig::kCalibrated);
  g.inlier_matches = inliers;
  g.E = EssentialFromPose(cam2_from_cam1);
  g.F = FundamentalFromPose(cam2_from_cam1, camera);
  g.H = Eigen::Matrix3d::Zero();
  const Eigen::Quaterniond q = cam2_from_cam1.rotation.normalized();
  g.qvec = Eigen::Vector4d(q.w(), q.x(), q.y(), q.z());
  // COLMAP stores the relative translation of a two-view geometry with unit
  // length (its scale is unobservable from two views).
  const double norm = cam2_from_cam1.translation.norm();
  g.tvec = norm > 0 ? Eigen::Vector3d(cam2_from_cam1.translation / norm)
                    : Eigen::Vector3d::Zero();
  return g;
}

// Verification of a posed pair: in the direction with more depth.
bool VerifyPosed(const RgbdSfmFrame& a, const RgbdSfmFrame& b,
                 const KeypointGrid& ga, const KeypointGrid& gb,
                 const Rigid3d& b_from_a, double radius,
                 const CameraIntrinsics& camera, const RgbdSfmOptions& o,
                 VerifiedImagePair* out) {
  GuidedMatchingOptions m = o.matching;
  m.radius_px = radius;
  const MatchMatrix matches =
      GuidedMatch(a.features, b.features, camera, b_from_a, ga, gb, m);
  const PairVerification v =
      VerifyPairEitherWay(a.features, b.features, camera, matches, ga, gb,
                          o.matching, o.verification);
  if (!v.success) return false;
  out->matches = v.matches;
  out->geometry = CalibratedGeometry(v.cam2_from_cam1, camera, v.inlier_matches);
  return true;
}

// An unplaced frame's pair: exhaustive matching, fundamental matrix RANSAC
// (COLMAP pixels, as stored).
bool VerifyUnposed(const RgbdSfmFrame& a, const RgbdSfmFrame& b,
                   const RgbdSfmOptions& o, VerifiedImagePair* out) {
  const MatchMatrix matches = ExhaustiveMatch(a.features, b.features, o.matching);
  if (matches.rows() < o.verification.min_num_inliers) return false;
  std::vector<cv::Point2d> p1, p2;
  for (Eigen::Index r = 0; r < matches.rows(); ++r) {
    const Eigen::Vector2d x1 = a.features.xy[matches(r, 0)];
    const Eigen::Vector2d x2 = b.features.xy[matches(r, 1)];
    p1.emplace_back(x1.x() + 0.5, x1.y() + 0.5);
    p2.emplace_back(x2.x() + 0.5, x2.y() + 0.5);
  }
  std::vector<uchar> mask;
  const cv::Mat f = cv::findFundamentalMat(p1, p2, cv::FM_RANSAC,
                                           o.verification.max_error_px,
                                           o.verification.ransac_confidence,
                                           mask);
  if (f.rows != 3 || f.cols != 3) return false;
  std::vector<std::pair<uint32_t, uint32_t>> kept;
  for (size_t r = 0; r < mask.size(); ++r) {
    if (mask[r]) kept.emplace_back(matches(r, 0), matches(r, 1));
  }
  if (static_cast<int>(kept.size()) < o.verification.min_num_inliers) return false;
  TwoViewGeometry g;
  g.config = static_cast<int>(TwoViewConfig::kUncalibrated);
  g.inlier_matches = MatchMatrix(kept.size(), 2);
  for (size_t r = 0; r < kept.size(); ++r) {
    g.inlier_matches(r, 0) = kept[r].first;
    g.inlier_matches(r, 1) = kept[r].second;
  }
  Eigen::Matrix3d fe;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) fe(r, c) = f.at<double>(r, c);
  }
  g.F = fe;
  out->matches = matches;
  out->geometry = g;
  return true;
}

}  // namespace

void RgbdSfmOptions::Check() const {
  odometry.Check();
  pairs.Check();
  matching.Check();
  verification.Check();
  depth.Check();
  if (!(pair_radius_base_px > 0 && pair_radius_per_frame_px >= 0 &&
        pair_radius_max_px >= pair_radius_base_px)) {
    throw std::invalid_argument(
        "RgbdSfmOptions: need pair_radius_base_px > 0, "
        "pair_radius_per_frame_px >= 0, pair_radius_max_px >= base");
  }
  if (fallback_neighbours < 0) {
    throw std::invalid_argument("RgbdSfmOptions.fallback_neighbours must be >= 0");
  }
  if (!(min_placed_fraction >= 0 && min_placed_fraction <= 1)) {
    throw std::invalid_argument(
        "RgbdSfmOptions.min_placed_fraction must be in [0, 1]");
  }
  if (depth_bracket_radius_px < 0) {
    throw std::invalid_argument(
        "RgbdSfmOptions.depth_bracket_radius_px must be >= 0");
  }
  if (coarse_depth_stride < 1 || num_threads < 1) {
    throw std::invalid_argument(
        "RgbdSfmOptions: coarse_depth_stride and num_threads must be >= 1");
  }
}

std::vector<RgbdSfmFrame> LoadRgbdSfmFrames(
    const Database& db,
    const std::function<cv::Mat(const std::string& name)>& depth_of,
    const RgbdSfmOptions& options) {
  std::vector<RgbdSfmFrame> frames;
  for (const DatabaseImage& image : db.ReadAllImages()) {  // by name
    RgbdSfmFrame f;
    f.image_id = image.image_id;
    f.camera_id = image.camera_id;
    f.name = image.name;
    const Keypoints kp = db.ReadKeypoints(image.image_id);
    f.features.descriptors = db.ReadDescriptors(image.image_id);
    if (f.features.descriptors.rows() != kp.size() ||
        (kp.size() > 0 && f.features.descriptors.cols() != 128)) {
      throw InputError(db.path(), "image " + image.name + " has " +
                                      std::to_string(kp.size()) +
                                      " keypoints but " +
                                      std::to_string(f.features.descriptors.rows()) +
                                      " x " +
                                      std::to_string(f.features.descriptors.cols()) +
                                      " descriptors (not SIFT?)");
    }
    if (kp.size() == 0) f.features.descriptors = DescriptorMatrix(0, 128);
    f.features.xy = kp.OpenCvPixels();
    f.features.depth.assign(f.features.xy.size(), 0.f);
    const cv::Mat d = depth_of(image.name);
    if (!d.empty()) {
      f.has_depth = true;
      const int br = options.depth_bracket_radius_px;
      if (br > 0) {
        f.features.depth_near.assign(f.features.xy.size(), 0.f);
        f.features.depth_far.assign(f.features.xy.size(), 0.f);
      }
      for (size_t k = 0; k < f.features.xy.size(); ++k) {
        const KeypointDepth kd =
            SampleKeypointDepth(d, f.features.xy[k], options.depth);
        if (kd.status == KeypointDepth::kValid) {
          f.features.depth[k] = kd.depth_m;
          continue;
        }
        if (br <= 0) continue;
        // The bracket: nearest and farthest valid depth around the keypoint,
        // widened by the flying-pixel tolerance.
        const int u0 = static_cast<int>(std::lround(f.features.xy[k].x()));
        const int v0 = static_cast<int>(std::lround(f.features.xy[k].y()));
        float lo = std::numeric_limits<float>::max(), hi = 0;
        for (int v = std::max(0, v0 - br); v <= std::min(d.rows - 1, v0 + br); ++v) {
          for (int u = std::max(0, u0 - br); u <= std::min(d.cols - 1, u0 + br); ++u) {
            const float z = d.at<float>(v, u);
            if (!(z >= options.depth.min_depth_m && z <= options.depth.max_depth_m)) {
              continue;
            }
            lo = std::min(lo, z);
            hi = std::max(hi, z);
          }
        }
        if (hi > 0) {
          const double tol = options.depth.flying_pixel_rel_threshold;
          f.features.depth_near[k] = static_cast<float>(lo * (1 - tol));
          f.features.depth_far[k] = static_cast<float>(hi * (1 + tol));
        }
      }
      f.coarse_depth = CoarseDepth::FromDepth(d, options.coarse_depth_stride,
                                              options.depth.min_depth_m,
                                              options.depth.max_depth_m);
    }
    frames.push_back(std::move(f));
  }
  return frames;
}

RgbdSfmResult RunRgbdSfm(const std::vector<RgbdSfmFrame>& frames,
                         const CameraIntrinsics& camera,
                         const RgbdSfmOptions& options) {
  options.Check();
  RgbdSfmResult out;
  const int n = static_cast<int>(frames.size());

  auto t0 = std::chrono::steady_clock::now();
  std::vector<FrameFeatures> features;
  features.reserve(n);
  for (const RgbdSfmFrame& f : frames) features.push_back(f.features);
  out.odometry = RunRgbdOdometry(features, camera, options.odometry);
  features.clear();
  out.seconds_odometry = SecondsSince(t0);

  std::vector<std::optional<Rigid3d>> poses(n);
  std::vector<CoarseDepth> coarse(n);
  int placed = 0;
  for (int i = 0; i < n; ++i) {
    poses[i] = out.odometry[i].world_from_cam;
    coarse[i] = frames[i].coarse_depth;
    if (poses[i]) {
      ++placed;
    } else {
      out.unplaced.push_back(i);
    }
  }
  out.usable = n > 0 && placed >= 3 &&
               placed >= options.min_placed_fraction * static_cast<double>(n);

  t0 = std::chrono::steady_clock::now();
  out.selected = SelectPairs(poses, coarse, camera, options.pairs);
  out.seconds_pairs = SecondsSince(t0);

  t0 = std::chrono::steady_clock::now();
  std::vector<std::unique_ptr<KeypointGrid>> grids(n);
  for (int i = 0; i < n; ++i) {
    grids[i] = std::make_unique<KeypointGrid>(frames[i].features.xy,
                                              camera.width, camera.height);
  }
  // Posed pairs, then the unplaced frames' pairs with their neighbours.
  struct Job {
    int i, j;
    bool posed, sequential;
    double overlap;
  };
  std::vector<Job> jobs;
  for (const SelectedPair& p : out.selected) {
    jobs.push_back({p.i, p.j, true, p.sequential, p.overlap});
  }
  std::vector<std::pair<int, int>> fallback;
  for (const int u : out.unplaced) {
    for (int d = 1; d <= options.fallback_neighbours; ++d) {
      for (const int v : {u - d, u + d}) {
        if (v < 0 || v >= n) continue;
        const std::pair<int, int> key(std::min(u, v), std::max(u, v));
        if (std::find(fallback.begin(), fallback.end(), key) != fallback.end()) {
          continue;
        }
        fallback.push_back(key);
        jobs.push_back({key.first, key.second, false, true, 0});
      }
    }
  }
  out.num_fallback_pairs_tried = static_cast<int>(fallback.size());
  std::vector<VerifiedImagePair> results(jobs.size());
  std::vector<char> ok(jobs.size(), 0);
  ParallelFor(static_cast<int>(jobs.size()), options.num_threads,
              [&](int, int begin, int end) {
                for (int k = begin; k < end; ++k) {
                  const Job& job = jobs[k];
                  VerifiedImagePair& r = results[k];
                  r.i = job.i;
                  r.j = job.j;
                  r.sequential = job.sequential;
                  r.overlap = job.overlap;
                  r.fallback = !job.posed;
                  if (job.posed) {
                    // The odometry's drift between two frames grows with
                    // their distance in time, and so does the radius.
                    const double radius =
                        std::min(options.pair_radius_max_px,
                                 options.pair_radius_base_px +
                                     options.pair_radius_per_frame_px *
                                         (job.j - job.i));
                    const Rigid3d j_from_i = poses[job.j]->Inverse() * *poses[job.i];
                    ok[k] = VerifyPosed(frames[job.i], frames[job.j],
                                        *grids[job.i], *grids[job.j], j_from_i,
                                        radius, camera, options, &r);
                  } else {
                    ok[k] = VerifyUnposed(frames[job.i], frames[job.j], options, &r);
                  }
                }
              });
  for (size_t k = 0; k < jobs.size(); ++k) {
    if (ok[k]) {
      out.verified.push_back(std::move(results[k]));
    } else {
      ++out.num_pairs_failed;
      out.failed.emplace_back(jobs[k].i, jobs[k].j);
    }
  }
  out.seconds_matching = SecondsSince(t0);
  return out;
}

void WriteRgbdSfmPairs(Database& db, const std::vector<RgbdSfmFrame>& frames,
                       const RgbdSfmResult& result) {
  db.InTransaction([&] {
    for (const VerifiedImagePair& p : result.verified) {
      const image_t a = frames[p.i].image_id, b = frames[p.j].image_id;
      db.WriteMatches(a, b, p.matches);
      db.WriteTwoViewGeometry(a, b, p.geometry);
    }
  });
}

Reconstruction OdometryModel(const Database& db,
                             const std::vector<RgbdSfmFrame>& frames,
                             const RgbdSfmResult& result) {
  Reconstruction rec;
  for (const DatabaseCamera& c : db.ReadAllCameras()) {
    ModelCamera m;
    m.camera_id = c.camera_id;
    m.model_id = c.model_id;
    m.width = c.width;
    m.height = c.height;
    m.params = c.params;
    rec.cameras.push_back(m);
  }
  for (size_t i = 0; i < frames.size(); ++i) {
    if (!result.odometry[i].world_from_cam) continue;
    ModelImage image;
    image.image_id = frames[i].image_id;
    image.camera_id = frames[i].camera_id;
    image.name = frames[i].name;
    image.cam_from_world = result.odometry[i].world_from_cam->Inverse();
    rec.images.push_back(image);
  }
  rec.Reindex();
  return rec;
}

}  // namespace treemorph
