#pragma once

// The two trunk boundary lines l_a, l_b of Eq. (4): Canny edges of the
// colour image near the left and right silhouette of the annotated trunk
// polygon, each fitted to a line by total least squares (after a RANSAC
// pass that drops bark texture and background edges).
//
// Pixels use the OpenCV convention (top-left pixel centre at 0, 0), as the
// LabelMe polygons do.

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

namespace treemorph {

struct TrunkEdgeOptions {
  // Gaussian pre-blur of the grey image before Canny (pixels).
  double blur_sigma_px = 1.0;
  // Canny hysteresis thresholds on the L2 gradient of the blurred 8-bit
  // grey image (Sobel 3x3 scale). Low, so that weak silhouettes survive;
  // the line RANSAC rejects texture.
  double canny_low = 20.0;
  double canny_high = 50.0;
  // Edges are searched within this many pixels of the polygon's silhouette
  // on each image row (covers annotation slack).
  int search_px = 10;
  // Edge pixels are weighted by exp(-d^2 / 2 s^2), d = distance from the
  // polygon's silhouette on the row, s = this (pixels).
  double proximity_sigma_px = 3.0;
  // Only edges whose gradient is within this angle of the row direction
  // (i.e. near-vertical edges, as a standing trunk's) count (degrees).
  double max_gradient_angle_deg = 40.0;
  // RANSAC line inlier distance (pixels) and iterations.
  double line_inlier_px = 1.5;
  int ransac_iterations = 400;
  // A boundary needs inlier edges on at least this fraction of the
  // polygon's rows.
  double min_row_fraction = 0.3;
  // Rows this close to the polygon's top or bottom are skipped (their
  // silhouette is the horizontal cut, not the trunk side).
  int skip_end_rows = 2;
  unsigned int seed = 7;
  void Check() const;  // throws std::invalid_argument naming the field
};

struct TrunkBoundaryLine {
  bool found = false;
  // a x + b y + c = 0 with a^2 + b^2 = 1 (pixels).
  Eigen::Vector3d line = Eigen::Vector3d::Zero();
  // The fitted segment's ends at the first and last supporting row.
  Eigen::Vector2d top = Eigen::Vector2d::Zero();
  Eigen::Vector2d bottom = Eigen::Vector2d::Zero();
  int num_edge_pixels = 0;  // inliers used by the final fit
  int num_rows = 0;         // rows with at least one inlier
  double rms_px = 0.0;      // TLS residual
};

struct TrunkBoundaryLines {
  TrunkBoundaryLine left, right;
  bool found() const { return left.found && right.found; }
};

// Filled mask (CV_8U, 255 inside) of a polygon in OpenCV pixel coordinates.
// A pixel is inside when its centre is (sub-pixel rasterisation).
cv::Mat TrunkPolygonMask(const std::vector<Eigen::Vector2d>& polygon,
                         cv::Size size);

// Total least squares line through points: minimises the sum of squared
// orthogonal distances. Returns (a, b, c), a^2 + b^2 = 1; `rms` receives the
// RMS orthogonal residual. Needs at least 2 distinct points.
Eigen::Vector3d FitLineTotalLeastSquares(
    const std::vector<Eigen::Vector2d>& points, double* rms = nullptr);

// Detects the left and right trunk boundary lines inside the silhouette
// band of `polygon` in the BGR (or grey) image. Throws
// std::invalid_argument for an empty image or a polygon with fewer than 3
// points; a boundary that is not found has found = false.
TrunkBoundaryLines DetectTrunkBoundaryLines(
    const cv::Mat& image, const std::vector<Eigen::Vector2d>& polygon,
    const TrunkEdgeOptions& options);

}  // namespace treemorph
