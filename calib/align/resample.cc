#include "calib/align/resample.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "absl/strings/str_format.h"
#include "calib/align/interpolate_internal.h"

namespace calib::align {
namespace {

absl::Status CheckValues(absl::Span<const double> values, int num_channels) {
  const size_t ch = static_cast<size_t>(num_channels);
  for (size_t k = 0; k < values.size(); ++k) {
    if (!std::isfinite(values[k])) {
      return absl::InvalidArgumentError(
          absl::StrFormat("values[%d][%d] = %g: must be finite", k / ch, k % ch, values[k]));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<ResampledStream> ResampleChecked(absl::Span<const double> sensor_timestamps_s,
                                                absl::Span<const double> values, int num_channels,
                                                absl::Span<const double> target_timestamps_s,
                                                double offset_s, const ResampleOptions& options) {
  if (absl::Status s = ValidateTimestamps(target_timestamps_s, "target_timestamps_s"); !s.ok()) {
    return s;
  }
  if (!std::isfinite(offset_s)) {
    return absl::InvalidArgumentError(absl::StrFormat("offset_s = %g: must be finite", offset_s));
  }
  const std::vector<double> filtered = MedianPrefilter(values, num_channels, options.median_window);
  std::vector<double> q(target_timestamps_s.size());
  for (size_t k = 0; k < q.size(); ++k) q[k] = target_timestamps_s[k] + offset_s;
  ResampledStream r;
  r.num_channels = num_channels;
  r.values.resize(q.size() * static_cast<size_t>(num_channels));
  r.in_span.resize(q.size());
  internal::InterpolateSorted(sensor_timestamps_s, filtered.data(), num_channels, q.data(),
                              q.size(), r.values.data(), r.in_span.data());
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

std::vector<double> MedianPrefilter(absl::Span<const double> values, int num_channels, int window) {
  std::vector<double> out(values.begin(), values.end());
  if (window <= 1 || num_channels < 1) return out;
  const size_t ch = static_cast<size_t>(num_channels);
  const int64_t n = static_cast<int64_t>(values.size() / ch);
  const int half = window / 2;
  std::vector<double> buf(static_cast<size_t>(window));
  for (size_t c = 0; c < ch; ++c) {
    for (int64_t i = 0; i < n; ++i) {
      for (int k = -half; k <= half; ++k) {
        const int64_t j = std::clamp<int64_t>(i + k, 0, n - 1);  // repeat the end samples
        buf[static_cast<size_t>(k + half)] = values[static_cast<size_t>(j) * ch + c];
      }
      std::nth_element(buf.begin(), buf.begin() + half, buf.end());
      out[static_cast<size_t>(i) * ch + c] = buf[static_cast<size_t>(half)];
    }
  }
  return out;
}

absl::StatusOr<ResampledStream> ResampleStream(absl::Span<const double> sensor_timestamps_s,
                                               absl::Span<const double> values, int num_channels,
                                               absl::Span<const double> target_timestamps_s,
                                               double offset_s, const ResampleOptions& options) {
  if (absl::Status s = CheckShape(sensor_timestamps_s, values.size(), num_channels, options);
      !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckValues(values, num_channels); !s.ok()) return s;
  return ResampleChecked(sensor_timestamps_s, values, num_channels, target_timestamps_s, offset_s,
                         options);
}

absl::StatusOr<ResampledStream> ResampleStream(absl::Span<const double> sensor_timestamps_s,
                                               absl::Span<const uint16_t> raw, int num_channels,
                                               absl::Span<const double> target_timestamps_s,
                                               double offset_s, const ResampleOptions& options) {
  if (absl::Status s = CheckShape(sensor_timestamps_s, raw.size(), num_channels, options);
      !s.ok()) {
    return s;
  }
  const std::vector<double> values(raw.begin(), raw.end());
  return ResampleChecked(sensor_timestamps_s, values, num_channels, target_timestamps_s, offset_s,
                         options);
}

}  // namespace calib::align
