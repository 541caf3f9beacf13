// RankQuantile: the q-quantile of a sample by rank, without interpolation.
//
// The robust statistics of the engine (clock-offset scoring, gross-outlier
// bounds) use this one definition: the element at rank floor(q * (n - 1)) of
// the sorted values. O(n) by nth_element; `values` must not be empty and q
// must be in [0, 1].
//
// Example:
//   double median = RankQuantile(residuals, 0.5);
#ifndef CALIB_QUANTILE_H_
#define CALIB_QUANTILE_H_

#include <algorithm>
#include <cstddef>
#include <vector>

namespace calib {

inline double RankQuantile(std::vector<double> values, double q) {
  const size_t k = static_cast<size_t>(q * static_cast<double>(values.size() - 1));
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(k), values.end());
  return values[k];
}

}  // namespace calib

#endif  // CALIB_QUANTILE_H_
