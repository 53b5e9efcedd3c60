#pragma once

// Order statistics shared by the robust estimators: one definition of each
// rule. Each takes a copy (nth_element reorders it) and returns 0 for an
// empty vector.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <utility>
#include <vector>

namespace treemorph {

// The median: the middle value, or the mean of the two middle values for
// an even count.
inline double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  const double upper = v[mid];
  if (v.size() % 2 == 1) return upper;
  return 0.5 * (upper + *std::max_element(v.begin(), v.begin() + mid));
}

// The upper median: the element of rank n / 2 (for an even count the
// larger of the two middle values): always one of the values, as the
// scale estimates (1.4826 x median absolute deviation) use it.
inline double UpperMedian(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// The normal-consistent robust spread: 1.4826 x the upper median of the
// absolute deviations from the upper median (0 for an empty vector).
inline double RobustSigma(const std::vector<double>& v) {
  const double med = UpperMedian(v);
  std::vector<double> a;
  a.reserve(v.size());
  for (double x : v) a.push_back(std::abs(x - med));
  return 1.4826 * UpperMedian(std::move(a));
}

// The q-quantile as one of the values: the element of rank
// floor(q (n - 1)), q clamped to [0, 1] (q = 0 the minimum, 1 the maximum).
inline double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const size_t k = static_cast<size_t>(std::floor(
      std::clamp(q, 0.0, 1.0) * static_cast<double>(v.size() - 1)));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k),
                   v.end());
  return v[k];
}

// The q-quantile interpolated linearly between the values of ranks
// floor(q (n - 1)) and the next, q clamped to [0, 1]; `sorted` ascending.
inline double InterpolatedQuantile(const std::vector<double>& sorted,
                                   double q) {
  if (sorted.empty()) return 0.0;
  const double pos =
      std::clamp(q, 0.0, 1.0) * static_cast<double>(sorted.size() - 1);
  const size_t i = static_cast<size_t>(std::floor(pos));
  if (i + 1 >= sorted.size()) return sorted.back();
  const double f = pos - static_cast<double>(i);
  return sorted[i] * (1 - f) + sorted[i + 1] * f;
}

}  // namespace treemorph
