#include "semantic/trunk_edges.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>
#include <set>
#include <stdexcept>

#include "colmap_ext/error.h"

namespace treemorph {
namespace {

struct EdgeSample {
  Eigen::Vector2d p;
  double weight;
  int row;
};

double LineDistance(const Eigen::Vector3d& l, const Eigen::Vector2d& p) {
  return std::abs(l(0) * p.x() + l(1) * p.y() + l(2));
}

TrunkBoundaryLine FitBoundary(const std::vector<EdgeSample>& samples,
                              int num_rows, const TrunkEdgeOptions& options,
                              std::mt19937* rng) {
  TrunkBoundaryLine out;
  if (samples.size() < 2) return out;
  std::uniform_int_distribution<int> pick(0,
                                          static_cast<int>(samples.size()) - 1);
  double best_score = -1.0;
  Eigen::Vector3d best = Eigen::Vector3d::Zero();
  const int min_dv = std::max(2, num_rows / 4);
  const double cos_max =
      std::cos(options.max_gradient_angle_deg * M_PI / 180.0);
  int row_min = samples.front().row, row_max = samples.front().row;
  for (const auto& s : samples) {
    row_min = std::min(row_min, s.row);
    row_max = std::max(row_max, s.row);
  }
  std::vector<double> row_best(row_max - row_min + 1, 0.0);
  for (int it = 0; it < options.ransac_iterations; ++it) {
    const EdgeSample& s1 = samples[pick(*rng)];
    const EdgeSample& s2 = samples[pick(*rng)];
    if (std::abs(s1.row - s2.row) < min_dv) continue;
    const Eigen::Vector2d d = (s2.p - s1.p).normalized();
    Eigen::Vector3d l(-d.y(), d.x(), 0.0);
    // A trunk side is near-vertical: the line's normal must pass the same
    // angle test as the edge pixels' gradients.
    if (std::abs(l(0)) < cos_max) continue;
    l(2) = -(l(0) * s1.p.x() + l(1) * s1.p.y());
    // Score: per row the strongest inlier only, so that a line is rated by
    // how many rows support it (a trunk side runs through all rows of the
    // band; an oblique background edge crosses it in a few rows, where it
    // may contribute several strong pixels).
    std::fill(row_best.begin(), row_best.end(), 0.0);
    for (const auto& s : samples) {
      if (LineDistance(l, s.p) < options.line_inlier_px) {
        double& b = row_best[s.row - row_min];
        b = std::max(b, s.weight);
      }
    }
    double score = 0.0;
    for (double b : row_best) score += b;
    if (score > best_score) {
      best_score = score;
      best = l;
    }
  }
  if (best_score <= 0.0) return out;
  Eigen::Vector3d line = best;
  std::vector<Eigen::Vector2d> inliers;
  std::set<int> rows;
  double rms = 0.0;
  for (int round = 0; round < 3; ++round) {
    inliers.clear();
    rows.clear();
    for (const auto& s : samples) {
      if (LineDistance(line, s.p) < options.line_inlier_px) {
        inliers.push_back(s.p);
        rows.insert(s.row);
      }
    }
    if (inliers.size() < 2) return out;
    line = FitLineTotalLeastSquares(inliers, &rms);
  }
  out.line = line;
  out.num_edge_pixels = static_cast<int>(inliers.size());
  out.num_rows = static_cast<int>(rows.size());
  out.rms_px = rms;
  const int r0 = *rows.begin(), r1 = *rows.rbegin();
  auto x_at = [&](double y) {
    return std::abs(line(0)) > 1e-12 ? -(line(1) * y + line(2)) / line(0) : 0.0;
  };
  out.top = Eigen::Vector2d(x_at(r0), r0);
  out.bottom = Eigen::Vector2d(x_at(r1), r1);
  out.found =
      out.num_rows >= std::max(2.0, options.min_row_fraction * num_rows);
  return out;
}

}  // namespace

void TrunkEdgeOptions::Check() const {
  RequireOption(blur_sigma_px >= 0.0, "TrunkEdgeOptions", "blur_sigma_px",
                "must be >= 0");
  RequireOption(canny_low >= 0.0 && canny_high >= canny_low, "TrunkEdgeOptions",
                "canny_high", "must be >= canny_low >= 0");
  RequireOption(search_px >= 1, "TrunkEdgeOptions", "search_px",
                "must be >= 1");
  RequireOption(proximity_sigma_px > 0.0, "TrunkEdgeOptions",
                "proximity_sigma_px", "must be > 0");
  RequireOption(max_gradient_angle_deg > 0.0 && max_gradient_angle_deg <= 90.0,
                "TrunkEdgeOptions", "max_gradient_angle_deg",
                "must be in (0, 90]");
  RequireOption(line_inlier_px > 0.0, "TrunkEdgeOptions", "line_inlier_px",
                "must be > 0");
  RequireOption(ransac_iterations >= 1, "TrunkEdgeOptions", "ransac_iterations",
                "must be >= 1");
  RequireOption(min_row_fraction > 0.0 && min_row_fraction <= 1.0,
                "TrunkEdgeOptions", "min_row_fraction", "must be in (0, 1]");
  RequireOption(skip_end_rows >= 0, "TrunkEdgeOptions", "skip_end_rows",
                "must be >= 0");
}

cv::Mat TrunkPolygonMask(const std::vector<Eigen::Vector2d>& polygon,
                         cv::Size size) {
  cv::Mat mask = cv::Mat::zeros(size, CV_8U);
  if (polygon.size() < 3) return mask;
  // cv::fillPoly treats integer coordinates as pixel centres; sub-pixel
  // vertices via the shift argument.
  constexpr int kShift = 8;
  std::vector<cv::Point> pts;
  pts.reserve(polygon.size());
  for (const auto& p : polygon) {
    pts.emplace_back(static_cast<int>(std::lround(p.x() * (1 << kShift))),
                     static_cast<int>(std::lround(p.y() * (1 << kShift))));
  }
  std::vector<std::vector<cv::Point>> polys{pts};
  cv::fillPoly(mask, polys, cv::Scalar(255), cv::LINE_8, kShift);
  return mask;
}

Eigen::Vector3d FitLineTotalLeastSquares(
    const std::vector<Eigen::Vector2d>& points, double* rms) {
  if (points.size() < 2) {
    throw std::invalid_argument("FitLineTotalLeastSquares: needs >= 2 points");
  }
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (const auto& p : points) cov += (p - mean) * (p - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(cov);
  const Eigen::Vector2d n = eig.eigenvectors().col(0).normalized();
  Eigen::Vector3d l(n.x(), n.y(), -n.dot(mean));
  if (rms) {
    *rms = std::sqrt(std::max(0.0, eig.eigenvalues()(0)) /
                     static_cast<double>(points.size()));
  }
  return l;
}

TrunkBoundaryLines DetectTrunkBoundaryLines(
    const cv::Mat& image, const std::vector<Eigen::Vector2d>& polygon,
    const TrunkEdgeOptions& options) {
  options.Check();
  if (image.empty()) {
    throw std::invalid_argument("DetectTrunkBoundaryLines: empty image");
  }
  if (polygon.size() < 3) {
    throw std::invalid_argument(
        "DetectTrunkBoundaryLines: polygon has fewer than 3 points");
  }
  cv::Mat gray;
  if (image.channels() == 3) {
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  } else if (image.channels() == 4) {
    cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  } else {
    gray = image;
  }
  if (gray.depth() != CV_8U) gray.convertTo(gray, CV_8U);
  if (options.blur_sigma_px > 0.0) {
    cv::GaussianBlur(gray, gray, cv::Size(0, 0), options.blur_sigma_px);
  }
  cv::Mat dx, dy, edges;
  cv::Sobel(gray, dx, CV_16S, 1, 0, 3);
  cv::Sobel(gray, dy, CV_16S, 0, 1, 3);
  cv::Canny(dx, dy, edges, options.canny_low, options.canny_high, true);

  const cv::Mat mask = TrunkPolygonMask(polygon, gray.size());
  int row_min = -1, row_max = -1;
  for (int v = 0; v < mask.rows; ++v) {
    if (cv::countNonZero(mask.row(v)) > 0) {
      if (row_min < 0) row_min = v;
      row_max = v;
    }
  }
  TrunkBoundaryLines out;
  if (row_min < 0) return out;
  const double cos_max =
      std::cos(options.max_gradient_angle_deg * M_PI / 180.0);
  auto magnitude = [&](int u, int v) {
    const double gx = dx.at<int16_t>(v, u), gy = dy.at<int16_t>(v, u);
    return std::sqrt(gx * gx + gy * gy);
  };
  std::vector<EdgeSample> left, right;
  int num_rows = 0;
  for (int v = row_min + options.skip_end_rows;
       v <= row_max - options.skip_end_rows; ++v) {
    const uint8_t* m = mask.ptr<uint8_t>(v);
    int xs = -1, xe = -1;
    for (int u = 0; u < mask.cols; ++u) {
      if (m[u]) {
        if (xs < 0) xs = u;
        xe = u;
      }
    }
    if (xs < 0) continue;
    ++num_rows;
    for (int side = 0; side < 2; ++side) {
      const int centre = side == 0 ? xs : xe;
      for (int u = std::max(1, centre - options.search_px);
           u <= std::min(mask.cols - 2, centre + options.search_px); ++u) {
        if (!edges.at<uint8_t>(v, u)) continue;
        const double gx = dx.at<int16_t>(v, u), gy = dy.at<int16_t>(v, u);
        const double g = std::sqrt(gx * gx + gy * gy);
        if (!(g > 0.0) || std::abs(gx) < cos_max * g) continue;
        // Sub-pixel position along the row: parabola through |grad|.
        const double gm = magnitude(u - 1, v), gp = magnitude(u + 1, v);
        const double denom = gm - 2.0 * g + gp;
        double offset = denom < 0.0 ? 0.5 * (gm - gp) / denom : 0.0;
        offset = std::clamp(offset, -0.5, 0.5);
        // Prefer edges near the annotated silhouette: the annotation is
        // the user's (or the tool's) trunk outline, a strong background
        // edge a few pixels away must not win over it.
        const double dist = (u + offset) - centre;
        const double prox =
            std::exp(-0.5 * dist * dist /
                     (options.proximity_sigma_px * options.proximity_sigma_px));
        EdgeSample s{Eigen::Vector2d(u + offset, v), g * prox, v};
        (side == 0 ? left : right).push_back(s);
      }
    }
  }
  std::mt19937 rng(options.seed);
  out.left = FitBoundary(left, num_rows, options, &rng);
  out.right = FitBoundary(right, num_rows, options, &rng);
  return out;
}

}  // namespace treemorph
