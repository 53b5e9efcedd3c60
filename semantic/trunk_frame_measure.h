#pragma once

// Trunk diameters frame by frame on a trunk frame set
// (colmap_ext/trunk_frame_set.h): the cylinder fit of trunk_fit.h with and
// without the 2D constraints of Eq. (4), and a plain reference estimate.

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/trunk_frame_set.h"
#include "semantic/trunk_fit.h"

namespace treemorph {

// "band rows 133-154" in a polygon's description (the rows where the
// caliper measured); nullopt when absent.
std::optional<std::pair<int, int>> ParseBandRows(const std::string& text);

// Plain estimate: mean polygon width (pixels inside, per row) over the band
// rows times the median depth of the polygon's depth pixels in those rows,
// over fx. Without band rows the polygon's middle third is used. nullopt
// when there is no valid depth there. Biased small by a few percent: the
// median depth of the visible surface lies about 0.87 r behind the front
// point while the silhouette belongs to the axis distance D.
std::optional<double> PlainTrunkDiameter(
    const cv::Mat& depth_m, const CameraIntrinsics& camera,
    const std::vector<Eigen::Vector2d>& polygon,
    std::optional<std::pair<int, int>> band_rows);

struct TrunkFrameMeasurement {
  std::string frame;          // stem
  std::string tree_id;        // from the trunk polygon
  TrunkFitResult full;        // with 2D constraints
  TrunkFitResult depth_only;  // without
  std::optional<double> plain_m;
  std::optional<double> ground_truth_m;
};

// Fits every annotated frame (first trunk polygon of each). Frames without a
// trunk polygon are skipped. `progress` (optional) is called after each.
std::vector<TrunkFrameMeasurement> MeasureTrunkFrames(
    const TrunkFrameSet& set, const TrunkFitOptions& options,
    const std::function<void(const TrunkFrameMeasurement&)>& progress =
        nullptr);

// Error statistics (millimetres) of one method over the frames it measured.
struct DiameterErrorStats {
  int num_frames = 0;    // frames with ground truth
  int num_measured = 0;  // of those, with an estimate
  double mae_mm = 0.0, median_abs_mm = 0.0, max_abs_mm = 0.0;
  double mean_signed_mm = 0.0;  // estimate - truth
};
enum class TrunkMethod { kFull, kDepthOnly, kPlain };
DiameterErrorStats ComputeDiameterErrors(
    const std::vector<TrunkFrameMeasurement>& measurements, TrunkMethod method);
// The estimate of one method; nullopt when it failed.
std::optional<double> MethodDiameter(const TrunkFrameMeasurement& m,
                                     TrunkMethod method);

// CSV text "frame,tree_id,trunk_diameter_m,status" (header first) for the
// chosen method; the diameter is empty when the fit failed.
std::string TrunkMeasurementsCsv(
    const std::vector<TrunkFrameMeasurement>& measurements, TrunkMethod method);

}  // namespace treemorph
