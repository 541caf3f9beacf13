// Internal to calib/align: the unchecked linear-interpolation sweep shared by
// ResampleStream and EstimateClockOffset. Callers validate first.
#ifndef CALIB_CALIB_ALIGN_INTERPOLATE_INTERNAL_H_
#define CALIB_CALIB_ALIGN_INTERPOLATE_INTERNAL_H_

#include <cstddef>
#include <cstdint>
#include <limits>

#include "absl/types/span.h"

namespace calib::align::internal {

// For non-decreasing t_s (n >= 1 samples of `channels` values each) and
// non-decreasing query times q (already on the stream's clock), writes
// out[k*channels + c] and in_span[k]. Targets outside [t_s.front(),
// t_s.back()] get NaN and in_span 0. One forward sweep: O(n + queries).
// `values` may be float (a large stream stored at half the size) or double;
// the interpolation is in double either way.
template <typename T>
inline void InterpolateSorted(absl::Span<const double> t_s, const T* values, int channels,
                              const double* q, size_t num_queries, double* out, uint8_t* in_span) {
  const size_t n = t_s.size();
  const size_t ch = static_cast<size_t>(channels);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  size_t i = 0;  // invariant: t_s[i] <= q (once q >= t_s[0])
  for (size_t k = 0; k < num_queries; ++k) {
    const double t = q[k];
    double* o = out + k * ch;
    if (!(t >= t_s[0]) || !(t <= t_s[n - 1])) {
      for (size_t c = 0; c < ch; ++c) o[c] = nan;
      if (in_span != nullptr) in_span[k] = 0;
      continue;
    }
    if (in_span != nullptr) in_span[k] = 1;
    // Advance to the last sample with t_s[i] <= t (the later of equal stamps).
    while (i + 1 < n && t_s[i + 1] <= t) ++i;
    if (i + 1 >= n) {  // t == the last stamp
      for (size_t c = 0; c < ch; ++c) o[c] = values[i * ch + c];
      continue;
    }
    const double w = (t - t_s[i]) / (t_s[i + 1] - t_s[i]);  // t_s[i+1] > t >= t_s[i]
    const T* a = values + i * ch;
    const T* b = a + ch;
    for (size_t c = 0; c < ch; ++c) {
      o[c] = static_cast<double>(a[c]) + w * (static_cast<double>(b[c]) - static_cast<double>(a[c]));
    }
  }
}

}  // namespace calib::align::internal

#endif  // CALIB_CALIB_ALIGN_INTERPOLATE_INTERNAL_H_
