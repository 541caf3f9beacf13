#include "calib/align/resample.h"

#include <algorithm>
#include <type_traits>
#include <cmath>
#include <string>

#include "absl/strings/str_format.h"
#include "calib/align/interpolate_internal.h"

namespace calib::align {
namespace {

// Work per ParallelFor chunk, fixed so that the split never depends on the
// thread count: 16384 samples x 24 channels (3 MB in, 3 MB out) or 8192
// targets are a few milliseconds each, so a 10-minute session gives dozens
// of chunks (balance) without the per-chunk cost mattering.
constexpr int64_t kPrefilterChunkSamples = 16384;
constexpr int64_t kInterpolateChunkTargets = 8192;

// The middle of three values (finite, as the callers check or the data are).
double Median3(double a, double b, double c) {
  return std::max(std::min(a, b), std::min(std::max(a, b), c));
}

// In sample blocks on `threads`; the first non-finite value overall is named
// (each block finds its first, the lowest block's wins), whatever the split.
template <typename T>
absl::Status CheckValues(absl::Span<const T> values, int num_channels, ThreadBudget* threads) {
  const size_t ch = static_cast<size_t>(num_channels);
  const int64_t n = static_cast<int64_t>(values.size() / ch);
  const int64_t chunks = NumChunks(n, kPrefilterChunkSamples);
  std::vector<size_t> first_bad(static_cast<size_t>(chunks), values.size());
  ParallelFor(threads, chunks, [&](int, int64_t chunk) {
    const size_t begin = static_cast<size_t>(chunk * kPrefilterChunkSamples) * ch;
    const size_t end = static_cast<size_t>(std::min(n, (chunk + 1) * kPrefilterChunkSamples)) * ch;
    for (size_t k = begin; k < end; ++k) {
      if (!std::isfinite(values[k])) {
        first_bad[static_cast<size_t>(chunk)] = k;
        return;
      }
    }
  });
  for (size_t k : first_bad) {
    if (k < values.size()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("values[%d][%d] = %g: must be finite", k / ch, k % ch, values[k]));
    }
  }
  return absl::OkStatus();
}

template <typename T>
absl::StatusOr<ResampledStream> ResampleChecked(absl::Span<const double> sensor_timestamps_s,
                                                absl::Span<const T> values, int num_channels,
                                                absl::Span<const double> target_timestamps_s,
                                                double offset_s, const ResampleOptions& options,
                                                ThreadBudget* threads) {
  if (absl::Status s = ValidateTimestamps(target_timestamps_s, "target_timestamps_s"); !s.ok()) {
    return s;
  }
  if (!std::isfinite(offset_s)) {
    return absl::InvalidArgumentError(absl::StrFormat("offset_s = %g: must be finite", offset_s));
  }
  // Window 1 reads `values` as they are (no copy of the stream).
  std::vector<double> filtered;
  if (options.median_window > 1) {
    if constexpr (std::is_same_v<T, double>) {
      filtered = MedianPrefilter(values, num_channels, options.median_window, threads);
    } else {
      filtered = MedianPrefilter(std::vector<double>(values.begin(), values.end()), num_channels,
                                 options.median_window, threads);
    }
  }
  std::vector<double> q(target_timestamps_s.size());
  for (size_t k = 0; k < q.size(); ++k) q[k] = target_timestamps_s[k] + offset_s;
  ResampledStream r;
  r.num_channels = num_channels;
  const size_t ch = static_cast<size_t>(num_channels);
  r.values.resize(q.size() * ch);
  r.in_span.resize(q.size());
  const int64_t num_targets = static_cast<int64_t>(q.size());
  ParallelFor(threads, NumChunks(num_targets, kInterpolateChunkTargets), [&](int, int64_t c) {
    const size_t begin = static_cast<size_t>(c * kInterpolateChunkTargets);
    const size_t end =
        static_cast<size_t>(std::min(num_targets, (c + 1) * kInterpolateChunkTargets));
    // Each block sweeps from the last sample at or before its first query
    // (or from 0): the sweep only moves forward, so it reaches the same
    // bracketing samples as one sweep over all targets, and the sub-stream's
    // first stamp is <= each of the block's queries exactly when the whole
    // stream's is, so the span flags agree too.
    const auto after =
        std::upper_bound(sensor_timestamps_s.begin(), sensor_timestamps_s.end(), q[begin]);
    const size_t first = after == sensor_timestamps_s.begin()
                             ? 0
                             : static_cast<size_t>(after - sensor_timestamps_s.begin()) - 1;
    if (options.median_window > 1) {
      internal::InterpolateSorted(sensor_timestamps_s.subspan(first), filtered.data() + first * ch,
                                  num_channels, q.data() + begin, end - begin,
                                  r.values.data() + begin * ch, r.in_span.data() + begin);
    } else {
      internal::InterpolateSorted(sensor_timestamps_s.subspan(first), values.data() + first * ch,
                                  num_channels, q.data() + begin, end - begin,
                                  r.values.data() + begin * ch, r.in_span.data() + begin);
    }
  });
  r.num_in_span = std::count(r.in_span.begin(), r.in_span.end(), uint8_t{1});
  return r;
}

absl::Status CheckShape(absl::Span<const double> sensor_timestamps_s, size_t num_values,
                        int num_channels, const ResampleOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (num_channels < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("num_channels = %d: must be >= 1", num_channels));
  }
  if (sensor_timestamps_s.empty()) {
    return absl::InvalidArgumentError("sensor_timestamps_s is empty: need >= 1 sample");
  }
  if (num_values != sensor_timestamps_s.size() * static_cast<size_t>(num_channels)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "values.size() = %d: must be sensor_timestamps_s.size() (%d) x num_channels (%d)",
        num_values, sensor_timestamps_s.size(), num_channels));
  }
  return ValidateTimestamps(sensor_timestamps_s, "sensor_timestamps_s");
}

}  // namespace

absl::Status ResampleOptions::Validate() const {
  if (median_window < 1 || median_window > 15 || median_window % 2 == 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "ResampleOptions.median_window = %d: must be odd and in [1, 15]", median_window));
  }
  return absl::OkStatus();
}

absl::Status ValidateTimestamps(absl::Span<const double> timestamps_s, const char* field) {
  for (size_t i = 0; i < timestamps_s.size(); ++i) {
    if (!std::isfinite(timestamps_s[i])) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s[%d] = %g: must be finite", field, i, timestamps_s[i]));
    }
    if (i > 0 && timestamps_s[i] < timestamps_s[i - 1]) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s[%d] = %.9g < %s[%d] = %.9g: must be non-decreasing", field, i,
                          timestamps_s[i], field, i - 1, timestamps_s[i - 1]));
    }
  }
  return absl::OkStatus();
}

std::vector<double> MedianPrefilter(absl::Span<const double> values, int num_channels, int window,
                                    ThreadBudget* threads) {
  std::vector<double> out(values.begin(), values.end());
  if (window <= 1 || num_channels < 1) return out;
  const size_t ch = static_cast<size_t>(num_channels);
  const int64_t n = static_cast<int64_t>(values.size() / ch);
  const int half = window / 2;
  // Blocks of samples, all channels of a sample together: reads and writes
  // walk the row-major arrays in order (one pass per channel would stride
  // over the whole stream num_channels times).
  ParallelFor(threads, NumChunks(n, kPrefilterChunkSamples), [&](int, int64_t chunk) {
    std::vector<double> buf(static_cast<size_t>(window));
    const int64_t begin = chunk * kPrefilterChunkSamples;
    const int64_t end = std::min(n, begin + kPrefilterChunkSamples);
    for (int64_t i = begin; i < end; ++i) {
      if (window == 3 && i > 0 && i + 1 < n) {
        // The default window away from the ends, by comparisons: the same
        // middle value nth_element picks (for finite values), without its
        // per-value setup; this halved the prefilter's time.
        const double* prev = values.data() + static_cast<size_t>(i - 1) * ch;
        const double* cur = prev + ch;
        const double* next = cur + ch;
        double* o = out.data() + static_cast<size_t>(i) * ch;
        for (size_t c = 0; c < ch; ++c) o[c] = Median3(prev[c], cur[c], next[c]);
        continue;
      }
      for (size_t c = 0; c < ch; ++c) {
        for (int k = -half; k <= half; ++k) {
          const int64_t j = std::clamp<int64_t>(i + k, 0, n - 1);  // repeat the end samples
          buf[static_cast<size_t>(k + half)] = values[static_cast<size_t>(j) * ch + c];
        }
        std::nth_element(buf.begin(), buf.begin() + half, buf.end());
        out[static_cast<size_t>(i) * ch + c] = buf[static_cast<size_t>(half)];
      }
    }
  });
  return out;
}

namespace {

// ResampleStream for a double or float stream: shape and values checked,
// then resampled.
template <typename T>
absl::StatusOr<ResampledStream> ResampleValues(absl::Span<const double> sensor_timestamps_s,
                                               absl::Span<const T> values, int num_channels,
                                               absl::Span<const double> target_timestamps_s,
                                               double offset_s, const ResampleOptions& options,
                                               ThreadBudget* threads) {
  if (absl::Status s = CheckShape(sensor_timestamps_s, values.size(), num_channels, options);
      !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckValues(values, num_channels, threads); !s.ok()) return s;
  return ResampleChecked(sensor_timestamps_s, values, num_channels, target_timestamps_s, offset_s,
                         options, threads);
}

}  // namespace

absl::StatusOr<ResampledStream> ResampleStream(absl::Span<const double> sensor_timestamps_s,
                                               absl::Span<const double> values, int num_channels,
                                               absl::Span<const double> target_timestamps_s,
                                               double offset_s, const ResampleOptions& options,
                                               ThreadBudget* threads) {
  return ResampleValues(sensor_timestamps_s, values, num_channels, target_timestamps_s, offset_s,
                        options, threads);
}

absl::StatusOr<ResampledStream> ResampleStream(absl::Span<const double> sensor_timestamps_s,
                                               absl::Span<const uint16_t> raw, int num_channels,
                                               absl::Span<const double> target_timestamps_s,
                                               double offset_s, const ResampleOptions& options,
                                               ThreadBudget* threads) {
  if (absl::Status s = CheckShape(sensor_timestamps_s, raw.size(), num_channels, options);
      !s.ok()) {
    return s;
  }
  const std::vector<double> values(raw.begin(), raw.end());
  return ResampleChecked(sensor_timestamps_s, absl::Span<const double>(values), num_channels,
                         target_timestamps_s, offset_s, options, threads);
}

absl::StatusOr<ResampledStream> ResampleStream(absl::Span<const double> sensor_timestamps_s,
                                               absl::Span<const float> values, int num_channels,
                                               absl::Span<const double> target_timestamps_s,
                                               double offset_s, const ResampleOptions& options,
                                               ThreadBudget* threads) {
  return ResampleValues(sensor_timestamps_s, values, num_channels, target_timestamps_s, offset_s,
                        options, threads);
}

}  // namespace calib::align
