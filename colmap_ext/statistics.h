#pragma once

// Order statistics shared by the robust estimators.

#include <algorithm>
#include <vector>

namespace treemorph {

// The upper median: the element of rank n / 2 (for an even count the
// larger of the two middle values); 0 for an empty vector. Takes a copy
// (nth_element reorders it).
inline double UpperMedian(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

}  // namespace treemorph
