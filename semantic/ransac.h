#pragma once

// The adaptive RANSAC loop shared by the trunk cylinder (cylinder_ransac.h)
// and the local ground (ground_plane.h) estimators, as COLMAP's
// RANSAC<Estimator>: draw a minimal sample, make a hypothesis, score it,
// keep the lowest cost, and stop once an all-inlier sample has been drawn
// with probability `confidence` given the best hypothesis' inlier ratio:
//   trials = log(1 - confidence) / log(1 - w^sample_size),
// never fewer than min_iterations nor more than max_iterations.

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

namespace treemorph {

struct RansacLoopOptions {
  int sample_size = 3;
  int min_iterations = 1;
  int max_iterations = 1000;
  double confidence = 0.99;
};

// Trials needed for `confidence` at inlier ratio w (RansacLoopOptions), or
// `current` when fewer are not needed (w = 0 or 1: no update).
inline int RequiredRansacTrials(double inlier_ratio,
                                const RansacLoopOptions& o, int current) {
  const double denom = std::log(1.0 - std::pow(inlier_ratio, o.sample_size));
  if (!(denom < 0.0)) return current;
  const double needed = std::log(1.0 - o.confidence) / denom;
  if (!(needed < current)) return current;
  return std::max(o.min_iterations, static_cast<int>(std::ceil(needed)));
}

struct RansacScore {
  double cost = std::numeric_limits<double>::infinity();  // lower is better
  int num_inliers = 0;
};

template <typename Model>
struct RansacLoopResult {
  std::optional<Model> best;
  RansacScore score;
  int num_iterations = 0;
};

// hypothesize() -> std::optional<Model> (nullopt: degenerate sample; the
// trial still counts); evaluate(model) -> std::optional<RansacScore>
// (nullopt: inadmissible model). A model replaces the best only with a
// strictly lower cost; the stopping rule uses its inliers / num_data.
template <typename Model, typename Hypothesize, typename Evaluate>
RansacLoopResult<Model> RunRansacLoop(const RansacLoopOptions& o,
                                      int num_data, Hypothesize&& hypothesize,
                                      Evaluate&& evaluate) {
  RansacLoopResult<Model> out;
  int max_iterations = o.max_iterations;
  int it = 0;
  for (; it < max_iterations; ++it) {
    std::optional<Model> model = hypothesize();
    if (!model) continue;
    const std::optional<RansacScore> score = evaluate(*model);
    if (!score || !(score->cost < out.score.cost)) continue;
    out.best = std::move(model);
    out.score = *score;
    max_iterations = RequiredRansacTrials(
        static_cast<double>(score->num_inliers) / num_data, o, max_iterations);
  }
  out.num_iterations = it;
  return out;
}

}  // namespace treemorph
