#include "colmap_ext/guided_matching.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <stdexcept>

#include "colmap_ext/row_dataset.h"

namespace treemorph {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Distance of p from the segment a-b.
double PointSegmentDistance(const Eigen::Vector2d& p, const Eigen::Vector2d& a,
                            const Eigen::Vector2d& b) {
  const Eigen::Vector2d d = b - a;
  const double len2 = d.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - a).dot(d) / len2, 0.0, 1.0) : 0.0;
  return (p - (a + t * d)).norm();
}

Rigid3d PoseFromCv(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Mat r;
  cv::Rodrigues(rvec, r);
  Eigen::Matrix3d rot;
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) rot(a, b) = r.at<double>(a, b);
  }
  return Rigid3d(rot, Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1),
                                      tvec.at<double>(2)));
}

void PoseToCv(const Rigid3d& pose, cv::Mat* rvec, cv::Mat* tvec) {
  cv::Mat r(3, 3, CV_64F);
  *tvec = cv::Mat(3, 1, CV_64F);
  const Eigen::Matrix3d rot = pose.RotationMatrix();
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) r.at<double>(a, b) = rot(a, b);
    tvec->at<double>(a) = pose.translation[a];
  }
  cv::Rodrigues(r, *rvec);
}

MatchMatrix SwapColumns(const MatchMatrix& m) {
  MatchMatrix s(m.rows(), 2);
  if (m.rows() == 0) return s;  // col(1) of a null data pointer: undefined
  s.col(0) = m.col(1);
  s.col(1) = m.col(0);
  return s;
}

struct Candidate {
  int index = -1;
  int best = std::numeric_limits<int>::max();  // squared distances
  int second = std::numeric_limits<int>::max();
};

// Best and second-best descriptor among `candidates` of `to` for row `from_k`
// of `from`.
Candidate BestOf(const FrameFeatures& from, int from_k, const FrameFeatures& to,
                 const std::vector<int>& candidates) {
  Candidate c;
  const uint8_t* a = from.descriptors.row(from_k).data();
  for (const int k : candidates) {
    // Only distances below the current second best matter: the sum stops
    // early past it (the result is the same).
    const int d = DescriptorDistanceSquaredBounded(a, to.descriptors.row(k).data(),
                                                   c.second);
    if (d < c.best) {
      c.second = c.best;
      c.best = d;
      c.index = k;
    } else if (d < c.second) {
      c.second = d;
    }
  }
  return c;
}

bool PassesRatio(const Candidate& c, const GuidedMatchingOptions& o) {
  if (c.index < 0) return false;
  const double best = std::sqrt(static_cast<double>(c.best));
  if (best > o.max_descriptor_distance) return false;
  if (c.second == std::numeric_limits<int>::max()) return true;
  return best < o.max_ratio * std::sqrt(static_cast<double>(c.second));
}

// One direction of the guided search: keypoints of `from` with depth (or a
// depth bracket), moved by to_from_from, searched in `to`. Appends (k_from,
// k_to, distance).
struct RawMatch {
  int k1, k2, distance;
};
void GuidedOneWay(const FrameFeatures& from, const FrameFeatures& to,
                  const CameraIntrinsics& camera, const Rigid3d& to_from_from,
                  const KeypointGrid& to_grid, const GuidedMatchingOptions& o,
                  bool swap, std::vector<RawMatch>* out) {
  std::vector<int> candidates;
  const Eigen::Matrix3d r = to_from_from.RotationMatrix();
  const bool brackets = from.depth_near.size() == from.xy.size() &&
                        from.depth_far.size() == from.xy.size();
  auto moved = [&](int k, double z) {
    return Eigen::Vector3d(r * BackProjectDepthPixel(camera, from.xy[k], z) +
                           to_from_from.translation);
  };
  for (int k = 0; k < from.size(); ++k) {
    const double z = from.depth[k];
    if (!(z > 0)) {
      if (!brackets || !(from.depth_near[k] > 0)) continue;
      // The epipolar segment between the bracket's depths.
      Eigen::Vector2d a, b;
      if (!camera.ImageFromCamera(moved(k, from.depth_near[k]), &a) ||
          !camera.ImageFromCamera(moved(k, from.depth_far[k]), &b)) {
        continue;
      }
      const double len = (b - a).norm();
      if (len > o.max_segment_px) continue;
      const Eigen::Vector2d mid = 0.5 * (a + b);
      if (mid.x() < -o.radius_px - len || mid.y() < -o.radius_px - len ||
          mid.x() > camera.width + o.radius_px + len ||
          mid.y() > camera.height + o.radius_px + len) {
        continue;
      }
      const double wide = o.radius_px + o.ratio_margin_px;
      to_grid.Query(mid, 0.5 * len + wide, &candidates);
      auto segment_distance = [&](int c) {
        return PointSegmentDistance(to.xy[c], a, b);
      };
      candidates.erase(std::remove_if(candidates.begin(), candidates.end(),
                                      [&](int c) { return segment_distance(c) > wide; }),
                       candidates.end());
      const Candidate c = BestOf(from, k, to, candidates);
      if (!PassesRatio(c, o) || segment_distance(c.index) > o.radius_px) continue;
      out->push_back(swap ? RawMatch{c.index, k, c.best}
                          : RawMatch{k, c.index, c.best});
      continue;
    }
    const Eigen::Vector3d x = moved(k, z);
    Eigen::Vector2d uv;
    if (!camera.ImageFromCamera(x, &uv)) continue;
    if (uv.x() < -o.radius_px || uv.y() < -o.radius_px ||
        uv.x() > camera.width + o.radius_px ||
        uv.y() > camera.height + o.radius_px) {
      continue;
    }
    // The ratio test looks wider than the search: the best candidate must
    // lie within radius_px of the prediction, and must beat every other
    // keypoint within radius_px + ratio_margin_px by the ratio. (Within the
    // search radius alone a lone wrong keypoint passes unopposed.)
    to_grid.Query(uv, o.radius_px + o.ratio_margin_px, &candidates);
    if (o.max_relative_depth_error > 0) {
      candidates.erase(
          std::remove_if(candidates.begin(), candidates.end(),
                         [&](int c) {
                           const double zc = to.depth[c];
                           return zc > 0 && std::abs(zc - x.z()) >
                                                o.max_relative_depth_error *
                                                    x.z();
                         }),
          candidates.end());
    }
    const Candidate c = BestOf(from, k, to, candidates);
    if (!PassesRatio(c, o)) continue;
    if ((to.xy[c.index] - uv).norm() > o.radius_px) continue;
    out->push_back(swap ? RawMatch{c.index, k, c.best}
                        : RawMatch{k, c.index, c.best});
  }
}

// Keeps, for every keypoint of either image, its closest match only.
MatchMatrix Unique(std::vector<RawMatch> raw, int n1, int n2) {
  std::sort(raw.begin(), raw.end(), [](const RawMatch& a, const RawMatch& b) {
    if (a.distance != b.distance) return a.distance < b.distance;
    if (a.k1 != b.k1) return a.k1 < b.k1;
    return a.k2 < b.k2;
  });
  std::vector<char> used1(n1, 0), used2(n2, 0);
  std::vector<std::pair<int, int>> kept;
  for (const RawMatch& m : raw) {
    if (used1[m.k1] || used2[m.k2]) continue;
    used1[m.k1] = used2[m.k2] = 1;
    kept.emplace_back(m.k1, m.k2);
  }
  std::sort(kept.begin(), kept.end());
  MatchMatrix out(kept.size(), 2);
  for (size_t i = 0; i < kept.size(); ++i) {
    out(i, 0) = static_cast<uint32_t>(kept[i].first);
    out(i, 1) = static_cast<uint32_t>(kept[i].second);
  }
  return out;
}

double SampsonPixels(const Eigen::Matrix3d& e, const Eigen::Vector2d& n1,
                     const Eigen::Vector2d& n2, double focal) {
  const Eigen::Vector3d x1(n1.x(), n1.y(), 1), x2(n2.x(), n2.y(), 1);
  const Eigen::Vector3d ex1 = e * x1, etx2 = e.transpose() * x2;
  const double num = x2.dot(ex1);
  const double den = ex1.x() * ex1.x() + ex1.y() * ex1.y() +
                     etx2.x() * etx2.x() + etx2.y() * etx2.y();
  if (!(den > 0)) return kInf;
  return std::abs(num) / std::sqrt(den) * focal;
}

}  // namespace

int FrameFeatures::NumWithDepth() const {
  return static_cast<int>(std::count_if(depth.begin(), depth.end(),
                                        [](float z) { return z > 0; }));
}

void FrameFeatures::Check() const {
  if ((!depth_near.empty() && depth_near.size() != xy.size()) ||
      depth_far.size() != depth_near.size()) {
    throw std::invalid_argument("FrameFeatures: depth brackets of another size");
  }
  if (depth.size() != xy.size() ||
      descriptors.rows() != static_cast<Eigen::Index>(xy.size()) ||
      descriptors.cols() != 128) {
    throw std::invalid_argument(
        "FrameFeatures: " + std::to_string(xy.size()) + " keypoints, " +
        std::to_string(depth.size()) + " depths and " +
        std::to_string(descriptors.rows()) + " x " +
        std::to_string(descriptors.cols()) + " descriptors");
  }
}

KeypointGrid::KeypointGrid(const std::vector<Eigen::Vector2d>& xy, int width,
                           int height, double cell_px)
    : xy_(&xy), cell_(cell_px) {
  cols_ = std::max(1, static_cast<int>(std::ceil(width / cell_)));
  rows_ = std::max(1, static_cast<int>(std::ceil(height / cell_)));
  cells_.resize(static_cast<size_t>(cols_) * rows_);
  for (size_t k = 0; k < xy.size(); ++k) {
    const int cx = std::clamp(static_cast<int>(xy[k].x() / cell_), 0, cols_ - 1);
    const int cy = std::clamp(static_cast<int>(xy[k].y() / cell_), 0, rows_ - 1);
    cells_[static_cast<size_t>(cy) * cols_ + cx].push_back(static_cast<int>(k));
  }
}

void KeypointGrid::Query(const Eigen::Vector2d& centre, double radius,
                         std::vector<int>* out) const {
  out->clear();
  const int x0 = std::max(0, static_cast<int>(std::floor((centre.x() - radius) / cell_)));
  const int x1 = std::min(cols_ - 1, static_cast<int>(std::floor((centre.x() + radius) / cell_)));
  const int y0 = std::max(0, static_cast<int>(std::floor((centre.y() - radius) / cell_)));
  const int y1 = std::min(rows_ - 1, static_cast<int>(std::floor((centre.y() + radius) / cell_)));
  const double r2 = radius * radius;
  for (int y = y0; y <= y1; ++y) {
    for (int x = x0; x <= x1; ++x) {
      for (const int k : cells_[static_cast<size_t>(y) * cols_ + x]) {
        if (((*xy_)[k] - centre).squaredNorm() <= r2) out->push_back(k);
      }
    }
  }
}

int DescriptorDistanceSquaredBounded(const uint8_t* a, const uint8_t* b,
                                     int bound) {
  int sum = 0;
  for (int block = 0; block < 128; block += 32) {
    for (int i = block; i < block + 32; ++i) {
      const int d = static_cast<int>(a[i]) - static_cast<int>(b[i]);
      sum += d * d;
    }
    if (sum >= bound) return sum;
  }
  return sum;
}

int DescriptorDistanceSquared(const uint8_t* a, const uint8_t* b) {
  int sum = 0;
  for (int i = 0; i < 128; ++i) {
    const int d = static_cast<int>(a[i]) - static_cast<int>(b[i]);
    sum += d * d;
  }
  return sum;
}

void GuidedMatchingOptions::Check() const {
  if (!(radius_px > 0)) {
    throw std::invalid_argument("GuidedMatchingOptions.radius_px must be > 0");
  }
  if (!(max_ratio > 0 && max_ratio <= 1)) {
    throw std::invalid_argument(
        "GuidedMatchingOptions.max_ratio must be in (0, 1]");
  }
  if (!(max_descriptor_distance > 0)) {
    throw std::invalid_argument(
        "GuidedMatchingOptions.max_descriptor_distance must be > 0");
  }
  if (!(ratio_margin_px >= 0)) {
    throw std::invalid_argument(
        "GuidedMatchingOptions.ratio_margin_px must be >= 0");
  }
  if (!(max_segment_px > 0)) {
    throw std::invalid_argument(
        "GuidedMatchingOptions.max_segment_px must be > 0");
  }
  if (!(max_relative_depth_error >= 0)) {
    throw std::invalid_argument(
        "GuidedMatchingOptions.max_relative_depth_error must be >= 0");
  }
}

void PairVerificationOptions::Check() const {
  if (!(max_error_px > 0)) {
    throw std::invalid_argument(
        "PairVerificationOptions.max_error_px must be > 0");
  }
  if (ransac_iterations < 1) {
    throw std::invalid_argument(
        "PairVerificationOptions.ransac_iterations must be >= 1");
  }
  if (!(ransac_confidence > 0 && ransac_confidence < 1)) {
    throw std::invalid_argument(
        "PairVerificationOptions.ransac_confidence must be in (0, 1)");
  }
  if (min_num_inliers < 6) {
    throw std::invalid_argument(
        "PairVerificationOptions.min_num_inliers must be >= 6");
  }
  if (!(rematch_radius_px >= 0)) {
    throw std::invalid_argument(
        "PairVerificationOptions.rematch_radius_px must be >= 0");
  }
  if (!(min_inlier_ratio >= 0 && min_inlier_ratio <= 1)) {
    throw std::invalid_argument(
        "PairVerificationOptions.min_inlier_ratio must be in [0, 1]");
  }
}

MatchMatrix GuidedMatch(const FrameFeatures& f1, const FrameFeatures& f2,
                        const CameraIntrinsics& camera,
                        const Rigid3d& cam2_from_cam1,
                        const KeypointGrid& grid1, const KeypointGrid& grid2,
                        const GuidedMatchingOptions& options) {
  std::vector<RawMatch> raw;
  GuidedOneWay(f1, f2, camera, cam2_from_cam1, grid2, options, false, &raw);
  GuidedOneWay(f2, f1, camera, cam2_from_cam1.Inverse(), grid1, options, true,
               &raw);
  return Unique(std::move(raw), f1.size(), f2.size());
}

MatchMatrix ExhaustiveMatch(const FrameFeatures& f1, const FrameFeatures& f2,
                            const GuidedMatchingOptions& options) {
  std::vector<int> all2(f2.size()), all1(f1.size());
  for (int k = 0; k < f2.size(); ++k) all2[k] = k;
  for (int k = 0; k < f1.size(); ++k) all1[k] = k;
  std::vector<int> best12(f1.size(), -1);
  std::vector<RawMatch> raw;
  for (int k = 0; k < f1.size(); ++k) {
    const Candidate c = BestOf(f1, k, f2, all2);
    if (PassesRatio(c, options)) best12[k] = c.index;
  }
  for (int k = 0; k < f2.size(); ++k) {
    const Candidate c = BestOf(f2, k, f1, all1);
    if (PassesRatio(c, options) && best12[c.index] == k) {
      raw.push_back({c.index, k, c.best});
    }
  }
  return Unique(std::move(raw), f1.size(), f2.size());
}

double MatchError(const FrameFeatures& f1, const FrameFeatures& f2,
                  const CameraIntrinsics& camera, const Rigid3d& cam2_from_cam1,
                  int k1, int k2) {
  Eigen::Vector2d uv;
  if (f1.depth[k1] > 0) {
    const Eigen::Vector3d x =
        cam2_from_cam1 * BackProjectDepthPixel(camera, f1.xy[k1], f1.depth[k1]);
    if (!camera.ImageFromCamera(x, &uv)) return kInf;
    return (uv - f2.xy[k2]).norm();
  }
  if (f2.depth[k2] > 0) {
    const Eigen::Vector3d x = cam2_from_cam1.Inverse() *
                              BackProjectDepthPixel(camera, f2.xy[k2],
                                                    f2.depth[k2]);
    if (!camera.ImageFromCamera(x, &uv)) return kInf;
    return (uv - f1.xy[k1]).norm();
  }
  // Bracketed keypoints: the distance to the epipolar segment between the
  // bracket's depths (the depth bounds constrain the match along the line,
  // which the Sampson distance does not).
  auto segment_error = [&](const FrameFeatures& fa, int ka, const Rigid3d& b_from_a,
                           const Eigen::Vector2d& xb) {
    Eigen::Vector2d p, q;
    if (!camera.ImageFromCamera(
            b_from_a * BackProjectDepthPixel(camera, fa.xy[ka], fa.depth_near[ka]), &p) ||
        !camera.ImageFromCamera(
            b_from_a * BackProjectDepthPixel(camera, fa.xy[ka], fa.depth_far[ka]), &q)) {
      return kInf;
    }
    return PointSegmentDistance(xb, p, q);
  };
  const bool b1 = f1.depth_near.size() == f1.xy.size() && f1.depth_near[k1] > 0;
  const bool b2 = f2.depth_near.size() == f2.xy.size() && f2.depth_near[k2] > 0;
  if (b1 && b2) {
    return std::max(segment_error(f1, k1, cam2_from_cam1, f2.xy[k2]),
                    segment_error(f2, k2, cam2_from_cam1.Inverse(), f1.xy[k1]));
  }
  if (b1) return segment_error(f1, k1, cam2_from_cam1, f2.xy[k2]);
  if (b2) return segment_error(f2, k2, cam2_from_cam1.Inverse(), f1.xy[k1]);
  const double focal = 0.5 * (camera.FocalX() + camera.FocalY());
  return SampsonPixels(EssentialFromPose(cam2_from_cam1),
                       camera.CameraFromImage(f1.xy[k1]),
                       camera.CameraFromImage(f2.xy[k2]), focal);
}

PairVerification VerifyPairWithDepth(const FrameFeatures& f1,
                                     const FrameFeatures& f2,
                                     const CameraIntrinsics& camera,
                                     const MatchMatrix& matches,
                                     const KeypointGrid* grid1,
                                     const KeypointGrid* grid2,
                                     const GuidedMatchingOptions& rematch,
                                     const PairVerificationOptions& options) {
  PairVerification out;
  out.matches = matches;
  // 3D (camera 1) -> normalised 2D (camera 2), in both directions: a match
  // whose image-2 keypoint has depth (and image-1 none) enters inverted.
  std::vector<cv::Point3d> object;
  std::vector<cv::Point2d> image;
  for (Eigen::Index i = 0; i < matches.rows(); ++i) {
    const int k1 = matches(i, 0), k2 = matches(i, 1);
    if (!(f1.depth[k1] > 0)) continue;
    const Eigen::Vector3d x = BackProjectDepthPixel(camera, f1.xy[k1], f1.depth[k1]);
    const Eigen::Vector2d n = camera.CameraFromImage(f2.xy[k2]);
    object.emplace_back(x.x(), x.y(), x.z());
    image.emplace_back(n.x(), n.y());
  }
  if (static_cast<int>(object.size()) < options.min_num_inliers) return out;
  const double focal = 0.5 * (camera.FocalX() + camera.FocalY());
  const cv::Mat k_identity = cv::Mat::eye(3, 3, CV_64F);
  cv::Mat rvec, tvec;
  std::vector<int> inliers;
  const bool ok = cv::solvePnPRansac(
      object, image, k_identity, cv::noArray(), rvec, tvec, false,
      options.ransac_iterations, options.max_error_px / focal,
      options.ransac_confidence, inliers, cv::SOLVEPNP_AP3P);
  if (!ok || static_cast<int>(inliers.size()) < options.min_num_inliers) {
    return out;
  }
  {
    std::vector<cv::Point3d> obj_in;
    std::vector<cv::Point2d> img_in;
    for (const int i : inliers) {
      obj_in.push_back(object[i]);
      img_in.push_back(image[i]);
    }
    cv::solvePnPRefineLM(obj_in, img_in, k_identity, cv::noArray(), rvec, tvec);
  }
  out.num_pnp_inliers = static_cast<int>(inliers.size());
  Rigid3d pose = PoseFromCv(rvec, tvec);

  if (grid1 && grid2 && options.rematch_radius_px > 0) {
    GuidedMatchingOptions tight = rematch;
    tight.radius_px = options.rematch_radius_px;
    out.matches = GuidedMatch(f1, f2, camera, pose, *grid1, *grid2, tight);
    // Refine once more on every re-matched point with depth in image 1 that
    // reprojects within the bound.
    std::vector<Eigen::Vector3d> obj_in;
    std::vector<Eigen::Vector2d> img_in;
    for (Eigen::Index i = 0; i < out.matches.rows(); ++i) {
      const int k1 = out.matches(i, 0), k2 = out.matches(i, 1);
      if (!(f1.depth[k1] > 0)) continue;
      if (MatchError(f1, f2, camera, pose, k1, k2) > options.max_error_px) {
        continue;
      }
      obj_in.push_back(BackProjectDepthPixel(camera, f1.xy[k1], f1.depth[k1]));
      img_in.push_back(camera.CameraFromImage(f2.xy[k2]));
    }
    if (static_cast<int>(obj_in.size()) >= options.min_num_inliers) {
      pose = RefinePoseLM(obj_in, img_in, pose);
    }
  }
  out.cam2_from_cam1 = pose;

  std::vector<std::pair<uint32_t, uint32_t>> kept;
  double sum_sq = 0;
  for (Eigen::Index i = 0; i < out.matches.rows(); ++i) {
    const int k1 = out.matches(i, 0), k2 = out.matches(i, 1);
    const double e = MatchError(f1, f2, camera, pose, k1, k2);
    if (e <= options.max_error_px) {
      kept.emplace_back(k1, k2);
      sum_sq += e * e;
    }
  }
  out.inlier_matches = MatchMatrix(kept.size(), 2);
  for (size_t i = 0; i < kept.size(); ++i) {
    out.inlier_matches(i, 0) = kept[i].first;
    out.inlier_matches(i, 1) = kept[i].second;
  }
  const int n = static_cast<int>(kept.size());
  out.rms_error_px = n > 0 ? std::sqrt(sum_sq / n) : 0;
  out.success =
      n >= options.min_num_inliers &&
      n >= options.min_inlier_ratio * static_cast<double>(out.matches.rows());
  return out;
}

Rigid3d RefinePoseLM(const std::vector<Eigen::Vector3d>& points,
                     const std::vector<Eigen::Vector2d>& normalised,
                     const Rigid3d& cam_from_points) {
  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> img;
  obj.reserve(points.size());
  img.reserve(points.size());
  for (size_t k = 0; k < points.size(); ++k) {
    obj.emplace_back(points[k].x(), points[k].y(), points[k].z());
    img.emplace_back(normalised[k].x(), normalised[k].y());
  }
  cv::Mat rvec, tvec;
  PoseToCv(cam_from_points, &rvec, &tvec);
  cv::solvePnPRefineLM(obj, img, cv::Mat::eye(3, 3, CV_64F), cv::noArray(), rvec,
                       tvec);
  return PoseFromCv(rvec, tvec);
}

PairVerification VerifyPairEitherWay(const FrameFeatures& f1,
                                     const FrameFeatures& f2,
                                     const CameraIntrinsics& camera,
                                     const MatchMatrix& matches,
                                     const KeypointGrid& grid1,
                                     const KeypointGrid& grid2,
                                     const GuidedMatchingOptions& rematch,
                                     const PairVerificationOptions& options) {
  if (f1.NumWithDepth() >= f2.NumWithDepth()) {
    return VerifyPairWithDepth(f1, f2, camera, matches, &grid1, &grid2, rematch,
                               options);
  }
  PairVerification v = VerifyPairWithDepth(f2, f1, camera, SwapColumns(matches),
                                           &grid2, &grid1, rematch, options);
  v.cam2_from_cam1 = v.cam2_from_cam1.Inverse();
  v.matches = SwapColumns(v.matches);
  v.inlier_matches = SwapColumns(v.inlier_matches);
  return v;
}

Eigen::Matrix3d EssentialFromPose(const Rigid3d& cam2_from_cam1) {
  return SkewSymmetric(cam2_from_cam1.translation) *
         cam2_from_cam1.RotationMatrix();
}

Eigen::Matrix3d FundamentalFromPose(const Rigid3d& cam2_from_cam1,
                                    const CameraIntrinsics& camera) {
  Eigen::Matrix3d k = camera.K();
  k(0, 2) += 0.5;  // COLMAP's pixel convention
  k(1, 2) += 0.5;
  const Eigen::Matrix3d k_inv = k.inverse();
  return k_inv.transpose() * EssentialFromPose(cam2_from_cam1) * k_inv;
}

}  // namespace treemorph
