// Resampling of the 1 kHz sensor stream at mocap timestamps (pipeline step 2,
// time alignment; docs/design.md).
//
// The sensor stream and the mocap stream are stamped by different clocks.
// With sensor_clock = mocap_clock + offset_s, the sensor value that belongs
// to a mocap frame stamped t is the sensor stream read at t + offset_s.
// ResampleStream does that read for every mocap frame, per channel, by linear
// interpolation between the two bracketing sensor samples.
//
// Why linear: the sensor stream is sampled at 1 kHz, far above the joint
// motion's bandwidth, so linear interpolation's error (<= h^2/8 * |angle''|,
// about 1e-5 rad for h = 1 ms at 100 rad/s^2) is far below the sensors' noise;
// it is exact for signals linear in time, never overshoots, and keeps a bad
// sample's influence local (cubic schemes ring around a spike).
//
// Single-sample ADC spikes (hundreds of counts, ~1e-4 per sample) would
// otherwise pass straight into the interpolated values, so a short running
// median over samples is applied first (ResampleOptions::median_window,
// default 3). A 3-sample median removes any isolated spike, and leaves every
// monotonic stretch of the signal exactly unchanged (the median of a
// monotonic triple is its middle sample), so it only touches turning points,
// by at most one sample step (a removed spike is likewise replaced by a
// neighbouring sample's value).
//
// Targets outside the sensor stream's span [first, last] (on the sensor
// clock) are flagged, not extrapolated; their values are NaN.
//
// Example:
//   absl::StatusOr<ResampledStream> r = ResampleStream(
//       session.sensor_timestamps_s, session.raw, session.joints.size(),
//       session.mocap_timestamps_s, /*offset_s=*/0.008);
//   if (r.ok() && r->in_span[f]) double raw_j = r->Value(f, j);
//
// Threads: MedianPrefilter and ResampleStream take an optional ThreadBudget
// (thread_budget.h; null = the caller's thread alone) and split their work
// into fixed blocks of samples / targets. Every output value is computed by
// the same arithmetic from the same inputs whichever block holds it, so the
// result is bit-identical for any number of threads.
#ifndef CALIB_CALIB_ALIGN_RESAMPLE_H_
#define CALIB_CALIB_ALIGN_RESAMPLE_H_

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "calib/thread_budget.h"

namespace calib::align {

struct ResampleOptions {
  // Running-median prefilter length in samples, applied per channel before
  // interpolation: odd, in [1, 15]; 1 switches it off. Default 3: removes
  // isolated single-sample spikes (two spikes in a row on one channel have
  // probability ~1e-8 per sample; use 5 if they occur). At the stream's two
  // ends the window is padded by repeating the end sample, so a spike in the
  // very first or last sample survives.
  int median_window = 3;

  // OK, or INVALID_ARGUMENT naming the field, its value and the rule.
  absl::Status Validate() const;
};

struct ResampledStream {
  int num_channels = 0;
  // [target][channel]; NaN where the target is out of span.
  std::vector<double> values;
  // Per target: 1 iff target + offset_s lies within the sensor stream's
  // [first, last] timestamps (inclusive).
  std::vector<uint8_t> in_span;
  int64_t num_in_span = 0;

  double Value(size_t target, int channel) const {
    return values[target * static_cast<size_t>(num_channels) + static_cast<size_t>(channel)];
  }
};

// Resamples `values` ([sample][channel], row-major, sensor_timestamps_s on
// the sensor clock) at target_timestamps_s (mocap clock), reading the stream
// at target + offset_s. Requirements, each an INVALID_ARGUMENT naming the
// field and index when broken: num_channels >= 1; values.size() ==
// sensor_timestamps_s.size() * num_channels; at least one sample; all
// timestamps, values and offset_s finite; both timestamp sequences
// non-decreasing. Equal sensor timestamps are allowed (the later sample wins
// at that instant). `threads` (not owned, may be null) lends extra threads to
// the prefilter and the interpolation; the result does not depend on it.
absl::StatusOr<ResampledStream> ResampleStream(absl::Span<const double> sensor_timestamps_s,
                                               absl::Span<const double> values, int num_channels,
                                               absl::Span<const double> target_timestamps_s,
                                               double offset_s,
                                               const ResampleOptions& options = {},
                                               ThreadBudget* threads = nullptr);

// The same for a stream stored as float (half the memory; float holds ADC
// counts and their medians exactly).
absl::StatusOr<ResampledStream> ResampleStream(absl::Span<const double> sensor_timestamps_s,
                                               absl::Span<const float> values, int num_channels,
                                               absl::Span<const double> target_timestamps_s,
                                               double offset_s,
                                               const ResampleOptions& options = {},
                                               ThreadBudget* threads = nullptr);

// The same for raw ADC counts (SimulatedSession::raw, uploads).
absl::StatusOr<ResampledStream> ResampleStream(absl::Span<const double> sensor_timestamps_s,
                                               absl::Span<const uint16_t> raw, int num_channels,
                                               absl::Span<const double> target_timestamps_s,
                                               double offset_s,
                                               const ResampleOptions& options = {},
                                               ThreadBudget* threads = nullptr);

// The running median over samples, per channel, of [sample][channel] values
// (window odd >= 1, end samples repeated as padding). Exposed for callers
// that read the same stream at many offsets (EstimateClockOffset).
// `threads` (not owned, may be null): blocks of samples run in parallel on
// it; the output is the same for any number of threads.
std::vector<double> MedianPrefilter(absl::Span<const double> values, int num_channels, int window,
                                    ThreadBudget* threads = nullptr);

// Checks timestamps as ResampleStream does (finite, non-decreasing);
// `field` prefixes the messages, e.g. "sensor_timestamps_s".
absl::Status ValidateTimestamps(absl::Span<const double> timestamps_s, const char* field);

}  // namespace calib::align

#endif  // CALIB_CALIB_ALIGN_RESAMPLE_H_
