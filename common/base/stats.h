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

// The median of `*v` (the mean of the two middle values for even n), reordering `*v`; 0 for an
// empty vector. O(n).
inline double MedianInPlace(std::vector<double>* v) {
  const size_t n = v->size(), h = n / 2;
  if (n == 0) return 0;
  std::nth_element(v->begin(), v->begin() + static_cast<std::ptrdiff_t>(h), v->end());
  if (n % 2) return (*v)[h];
  return 0.5 * ((*v)[h] + *std::max_element(v->begin(), v->begin() + static_cast<std::ptrdiff_t>(h)));
}

// The same on a copy.
inline double Median(std::vector<double> v) { return MedianInPlace(&v); }

}  // namespace facerig
