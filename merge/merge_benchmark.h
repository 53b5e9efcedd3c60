#pragma once

// The merge benchmark (scripts/bench_merge.sh, `treemorph bench_merge`): a
// synthetic two-sided row with exact ground truth (synthetic_two_sided.h),
// optionally with injected drift on the back side (drift.h), merged by
//  (a) the initial transformation only (Eqs. (5)-(7));
//  (b) (a) followed by rigid point-to-point ICP (PCL) of the back side's
//      dense surface cloud onto the front side's (icp_alignment.h);
//  (d) (a) followed by semantic BA (Eq. (9), semantic_ba.h) with the
//      default options;
//  (d0) as (d) without the pre-alignment stage (Eq. (9) solved directly
//      from the initial transformation, the behaviour before issue 6).
// Variant (c) of the issue (stock COLMAP mapping both sides + model_merger)
// needs real SfM and is not part of this synthetic benchmark.
//
// Protocol. The generated cameras are exact; so that every variant starts
// from what a single-side pipeline delivers, each side is first adjusted
// alone with Eq. (2) (SemanticBundleAdjust with use_semantics = false and an
// identity front_from_back; its semantics follow their frames) unless
// presolve_sides is false. Then the drift (if any) is injected into the
// back side. Figures per variant:
//  * trunk misalignment front vs back at the measurement height
//    (alignment_metrics.h, ComputeRowAlignment): mean and max;
//  * camera ATE: every camera of both sides in the merged frame against the
//    truth after ONE rigid transform of the whole merged row (Kabsch):
//    RMS and max;
//  * wall time of the variant including the initial transformation.

#include <cstdint>
#include <string>
#include <vector>

#include "merge/alignment_metrics.h"
#include "merge/drift.h"
#include "merge/icp_alignment.h"
#include "merge/semantic_ba.h"
#include "merge/synthetic_two_sided.h"

namespace treemorph {

struct MergeBenchmarkOptions {
  SyntheticTwoSidedOptions scene;  // surface points needed for (b)
  bool drift = false;
  DriftOptions drift_options;
  bool presolve_sides = true;
  SemanticBundleAdjustmentOptions semantic_ba;
  IcpOptions icp;
  bool run_icp = true;
  bool run_without_prealignment = true;  // variant (d0)
  void Check() const;  // std::invalid_argument naming the field
};

struct MergeVariantResult {
  std::string name;         // "a", "b", "d", "d0"
  std::string description;  // one line
  AlignmentSummary trunks;
  double ate_rms_m = 0, ate_max_m = 0;
  double time_s = 0;
  std::string note;  // e.g. ICP convergence, BA termination
};

struct MergeBenchmarkResult {
  size_t num_trees = 0, num_images = 0;
  double drift_max_camera_displacement_m = 0;
  double drift_final_yaw_deg = 0;
  double presolve_time_s = 0;
  std::string initial_transform_status;
  std::vector<MergeVariantResult> variants;
};

MergeBenchmarkResult RunMergeBenchmark(const MergeBenchmarkOptions& options);
std::string MergeBenchmarkToJson(const MergeBenchmarkOptions& options,
                                 const MergeBenchmarkResult& result);

}  // namespace treemorph
