#include "colmap_ext/statistics.h"

#include <gtest/gtest.h>

#include <vector>

namespace treemorph {
namespace {

TEST(Statistics, MedianAveragesTheTwoMiddleValues) {
  EXPECT_EQ(Median({}), 0.0);
  EXPECT_EQ(Median({3.0}), 3.0);
  EXPECT_EQ(Median({5.0, 1.0, 3.0}), 3.0);
  EXPECT_EQ(Median({4.0, 1.0, 3.0, 10.0}), 3.5);
}

TEST(Statistics, UpperMedianIsTheValueOfRankHalfN) {
  EXPECT_EQ(UpperMedian({}), 0.0);
  EXPECT_EQ(UpperMedian({5.0, 1.0, 3.0}), 3.0);
  EXPECT_EQ(UpperMedian({4.0, 1.0, 3.0, 10.0}), 4.0);
}

TEST(Statistics, RobustSigmaIsTheScaledMedianAbsoluteDeviation) {
  EXPECT_EQ(RobustSigma({}), 0.0);
  // Upper median 3; deviations 2, 1, 0, 1, 97 -> upper median 1.
  EXPECT_DOUBLE_EQ(RobustSigma({1.0, 2.0, 3.0, 4.0, 100.0}), 1.4826);
}

TEST(Statistics, QuantileIsTheValueOfRankFloorQNMinusOne) {
  std::vector<double> v;
  for (int i = 10; i >= 0; --i) v.push_back(i);  // 0..10, reversed
  EXPECT_EQ(Quantile(v, 0.0), 0.0);
  EXPECT_EQ(Quantile(v, 1.0), 10.0);
  EXPECT_EQ(Quantile(v, 0.5), 5.0);
  EXPECT_EQ(Quantile(v, 0.95), 9.0);   // floor(9.5)
  EXPECT_EQ(Quantile(v, 0.05), 0.0);   // floor(0.5)
  EXPECT_EQ(Quantile(v, -0.5), 0.0);   // clamped
  EXPECT_EQ(Quantile(v, 7.0), 10.0);
  EXPECT_EQ(Quantile({}, 0.5), 0.0);
  EXPECT_EQ(Quantile({2.0, 1.0}, 0.5), 1.0);  // the lower of two
}

TEST(Statistics, InterpolatedQuantileIsLinearBetweenRanks) {
  const std::vector<double> sorted = {0.0, 10.0, 20.0, 40.0};
  EXPECT_EQ(InterpolatedQuantile(sorted, 0.0), 0.0);
  EXPECT_EQ(InterpolatedQuantile(sorted, 1.0), 40.0);
  EXPECT_DOUBLE_EQ(InterpolatedQuantile(sorted, 0.5), 15.0);  // pos 1.5
  EXPECT_DOUBLE_EQ(InterpolatedQuantile(sorted, 0.9), 34.0);  // pos 2.7
  EXPECT_EQ(InterpolatedQuantile({}, 0.5), 0.0);
  EXPECT_EQ(InterpolatedQuantile({7.0}, 0.3), 7.0);
}

}  // namespace
}  // namespace treemorph
