#pragma once

// Accuracy of a row's measurements against its ground truth (the synthetic
// rows' ground_truth.json, or field measurements of a real row): per tree the
// measured and true trunk diameter (both sides jointly, Eq. (8), and each
// side alone), tree height, alpha-shape volume against the true canopy
// volume, convex-hull volume against the true convex-hull volume and the
// cylinder model against the true canopy volume; and the row's mean / max
// absolute errors. A tree that was not measured, or has no true value, is
// left out of that quantity's statistics and counted.

#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/ground_truth.h"

namespace treemorph {

// One row of measurements.csv (the contract columns this needs).
struct MeasuredTree {
  std::string tree_id;
  std::string status;
  std::optional<double> trunk_diameter_m;
  std::optional<double> trunk_diameter_front_m;
  std::optional<double> trunk_diameter_back_m;
  std::optional<double> tree_height_m;
  std::optional<double> canopy_volume_alpha_m3;
  std::optional<double> canopy_volume_convex_hull_m3;
  std::optional<double> canopy_volume_cylinder_m3;
  std::optional<bool> top_observed;
};

// Reads measurements.csv (header required: tree_id and status; every other
// known column optional; empty field = not measured). InputError naming the
// file and line on a malformed file.
std::vector<MeasuredTree> ReadMeasuredTrees(const std::string& path);
std::vector<MeasuredTree> ParseMeasuredTrees(const std::string& csv_text,
                                             const std::string& path);

// The quantities compared; `relative` ones are reported in percent of the
// true value, the others as absolute differences in the field's unit.
enum class Quantity {
  kDiameter,       // trunk_diameter_m vs trunk.diameter_m         (m)
  kDiameterFront,  // trunk_diameter_front_m vs trunk.diameter_m   (m)
  kDiameterBack,   // trunk_diameter_back_m vs trunk.diameter_m    (m)
  kHeight,         // tree_height_m vs height_m                    (m)
  kVolumeAlpha,    // canopy_volume_alpha_m3 vs canopy_volume_m3    (%)
  kVolumeHull,     // convex hull vs canopy_convex_hull_volume_m3  (%)
  kVolumeCylinder  // cylinder model vs canopy_volume_m3           (%)
};
constexpr int kNumQuantities = 7;
const char* QuantityName(Quantity q);  // "trunk_diameter", ...
bool QuantityIsRelative(Quantity q);

struct QuantityError {
  std::optional<double> measured, truth;
  // measured - truth (absolute quantities) or 100 (measured - truth) / truth.
  std::optional<double> error;
};

struct TreeEvaluation {
  std::string tree_id;
  std::string status;  // the measurement's status, or "not_measured"
  QuantityError q[kNumQuantities];
};

struct QuantitySummary {
  Quantity quantity = Quantity::kDiameter;
  size_t num_compared = 0;
  size_t num_missing = 0;  // true value known, no measurement
  double mean_abs_error = 0, max_abs_error = 0, mean_error = 0;
  double rms_error = 0;
};

struct RowEvaluation {
  std::vector<TreeEvaluation> trees;  // ground-truth order
  std::vector<QuantitySummary> summary;  // one per Quantity, in enum order
  std::vector<std::string> unknown_trees;  // measured, absent from the truth
};

// Trees of the truth whose "synth.captured" is false (outside a
// region-of-interest capture) are skipped.
RowEvaluation EvaluateMeasurements(const std::vector<MeasuredTree>& measured,
                                   const GroundTruth& truth);

std::string RowEvaluationToJson(const RowEvaluation& e);
// A fixed-width table: one line per tree, then the summary.
std::string RowEvaluationTable(const RowEvaluation& e);

}  // namespace treemorph
