#include "semantic/ransac.h"

#include <gtest/gtest.h>

#include <vector>

namespace treemorph {
namespace {

TEST(RequiredRansacTrials, FollowsTheAllInlierSampleProbability) {
  RansacLoopOptions o;
  o.sample_size = 3;
  o.confidence = 0.99;
  o.min_iterations = 10;
  // log(0.01) / log(1 - 0.5^3) = 34.49 -> 35.
  EXPECT_EQ(RequiredRansacTrials(0.5, o, 1000), 35);
  // Never more than the current bound, never fewer than the minimum.
  EXPECT_EQ(RequiredRansacTrials(0.5, o, 20), 20);
  EXPECT_EQ(RequiredRansacTrials(0.99, o, 1000), 10);
  // No inliers (or all of them) leave the bound as it is.
  EXPECT_EQ(RequiredRansacTrials(0.0, o, 500), 500);
  EXPECT_EQ(RequiredRansacTrials(1.0, o, 500), 10);
  o.sample_size = 2;  // log(0.01) / log(1 - 0.25) = 16.0 -> 17
  o.min_iterations = 1;
  EXPECT_EQ(RequiredRansacTrials(0.5, o, 1000), 17);
}

// A "model" is the index of a datum; its cost is the distance to 7, its
// inliers the data within 1 of it. The loop keeps the lowest cost, counts
// degenerate and inadmissible trials, and stops at the adaptive bound.
TEST(RunRansacLoop, KeepsTheLowestCostAndStopsAtTheAdaptiveBound) {
  const std::vector<double> data = {0, 1, 2, 6.5, 7, 7.2, 7.4, 20, 21, 22};
  RansacLoopOptions o;
  o.sample_size = 1;
  o.min_iterations = 1;
  o.max_iterations = 1000;
  o.confidence = 0.99;
  int draw = 0, evaluated = 0;
  const RansacLoopResult<int> r = RunRansacLoop<int>(
      o, static_cast<int>(data.size()),
      [&]() -> std::optional<int> {
        const int i = draw++ % static_cast<int>(data.size());
        if (i == 1) return std::nullopt;  // degenerate sample
        return i;
      },
      [&](int i) -> std::optional<RansacScore> {
        ++evaluated;
        if (i == 9) return std::nullopt;  // inadmissible
        RansacScore s;
        s.cost = std::abs(data[i] - 7.0);
        for (double x : data) s.num_inliers += std::abs(x - data[i]) <= 1.0;
        return s;
      });
  ASSERT_TRUE(r.best.has_value());
  // Index 3 (6.5, 4 inliers: w = 0.4) sets the bound
  // log(0.01) / log(0.6) = 9.02 -> 10 trials; index 4 (cost 0) wins.
  EXPECT_EQ(*r.best, 4);
  EXPECT_EQ(r.score.cost, 0.0);
  EXPECT_EQ(r.score.num_inliers, 4);
  EXPECT_EQ(r.num_iterations, 10);
  EXPECT_EQ(draw, 10);
  EXPECT_EQ(evaluated, 9);  // all but the degenerate draw (9 is refused)
}

}  // namespace
}  // namespace treemorph
