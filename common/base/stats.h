// Small order statistics shared across the tree.
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

namespace facerig {

// The upper median of `*v` (element n/2 in sorted order; for even n the larger of the two middle
// values), reordering `*v`; 0 for an empty vector. O(n) (nth_element).
inline double UpperMedianInPlace(std::vector<double>* v) {
  if (v->empty()) return 0;
  auto mid = v->begin() + static_cast<std::ptrdiff_t>(v->size() / 2);
  std::nth_element(v->begin(), mid, v->end());
  return *mid;
}

// The same on a copy.
inline double UpperMedian(std::vector<double> v) { return UpperMedianInPlace(&v); }

}  // namespace facerig
