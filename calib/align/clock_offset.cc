#include "calib/align/clock_offset.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "absl/strings/str_format.h"
#include "calib/align/interpolate_internal.h"
#include "calib/align/resample.h"

namespace calib::align {
namespace {

absl::Status Bad(const char* field, double value, const char* rule) {
  return absl::InvalidArgumentError(
      absl::StrFormat("ClockOffsetOptions.%s = %g: %s", field, value, rule));
}

double Percentile(std::vector<double> v, double p) {
  const size_t k = static_cast<size_t>(p * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

// Everything the cost needs, fixed before the search so every candidate
// offset is scored on the same frames.
class VelocityCorrelation {
 public:
  VelocityCorrelation(absl::Span<const double> sensor_t_s, std::vector<double> sensor_values,
                      int joints, std::vector<double> query_base_s, int k)
      : sensor_t_s_(sensor_t_s),
        sensor_(std::move(sensor_values)),
        joints_(joints),
        base_s_(std::move(query_base_s)),
        k_(k),
        read_(base_s_.size() * static_cast<size_t>(joints)),
        q_(base_s_.size()) {}

  // Sensor angles at base + d: [g][joint]. Valid until the next call.
  const std::vector<double>& Read(double d) {
    for (size_t g = 0; g < base_s_.size(); ++g) q_[g] = base_s_[g] + d;
    internal::InterpolateSorted(sensor_t_s_, sensor_.data(), joints_, q_.data(), q_.size(),
                                read_.data(), nullptr);
    return read_;
  }

  // Sensor velocity of joint j at velocity frame f (query index f + k).
  double SensorVelocity(size_t f, int j, const std::vector<double>& read) const {
    const size_t J = static_cast<size_t>(joints_);
    const size_t lo = f, hi = f + 2 * static_cast<size_t>(k_);
    return (read[hi * J + static_cast<size_t>(j)] - read[lo * J + static_cast<size_t>(j)]) /
           (base_s_[hi] - base_s_[lo]);
  }

  size_t num_velocity_frames() const { return base_s_.size() - 2 * static_cast<size_t>(k_); }

 private:
  absl::Span<const double> sensor_t_s_;
  std::vector<double> sensor_;
  int joints_;
  std::vector<double> base_s_;
  int k_;
  std::vector<double> read_;
  std::vector<double> q_;
};

}  // namespace

absl::Status ClockOffsetOptions::Validate() const {
  if (!std::isfinite(search_min_s) || std::abs(search_min_s) > 10)
    return Bad("search_min_s", search_min_s, "must be in [-10, 10]");
  if (!std::isfinite(search_max_s) || std::abs(search_max_s) > 10 || search_max_s <= search_min_s)
    return Bad("search_max_s", search_max_s, "must be in [-10, 10] and > search_min_s");
  if (!std::isfinite(grid_step_s) || grid_step_s <= 0 ||
      grid_step_s * 4 > search_max_s - search_min_s)
    return Bad("grid_step_s", grid_step_s, "must be > 0 and <= (search_max_s - search_min_s) / 4");
  if (!std::isfinite(refine_tolerance_s) || refine_tolerance_s <= 0 ||
      refine_tolerance_s > grid_step_s)
    return Bad("refine_tolerance_s", refine_tolerance_s, "must be in (0, grid_step_s]");
  if (!std::isfinite(velocity_half_window_s) || velocity_half_window_s <= 0 ||
      velocity_half_window_s > 1)
    return Bad("velocity_half_window_s", velocity_half_window_s, "must be in (0, 1]");
  if (median_window < 1 || median_window > 15 || median_window % 2 == 0)
    return Bad("median_window", median_window, "must be odd and in [1, 15]");
  if (!std::isfinite(min_motion_rad) || min_motion_rad < 0)
    return Bad("min_motion_rad", min_motion_rad, "must be >= 0");
  if (min_frames < 10) return Bad("min_frames", static_cast<double>(min_frames), "must be >= 10");
  if (!std::isfinite(min_peak_correlation) || min_peak_correlation < -1 || min_peak_correlation > 1)
    return Bad("min_peak_correlation", min_peak_correlation, "must be in [-1, 1]");
  if (!std::isfinite(second_peak_exclusion_s) || second_peak_exclusion_s < 0)
    return Bad("second_peak_exclusion_s", second_peak_exclusion_s, "must be >= 0");
  return absl::OkStatus();
}

absl::StatusOr<ClockOffsetEstimate> EstimateClockOffset(
    absl::Span<const double> mocap_timestamps_s, const Eigen::MatrixXd& marker_angles_rad,
    absl::Span<const double> sensor_timestamps_s, absl::Span<const double> sensor_angles_rad,
    const ClockOffsetOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const int J = static_cast<int>(marker_angles_rad.rows());
  const size_t F = mocap_timestamps_s.size();
  const size_t S = sensor_timestamps_s.size();
  if (J < 1) return absl::InvalidArgumentError("marker_angles_rad has no rows: need >= 1 joint");
  if (static_cast<size_t>(marker_angles_rad.cols()) != F) {
    return absl::InvalidArgumentError(
        absl::StrFormat("marker_angles_rad.cols() = %d: must be mocap_timestamps_s.size() = %d",
                        marker_angles_rad.cols(), F));
  }
  if (S < 2) {
    return absl::InvalidArgumentError(
        absl::StrFormat("sensor_timestamps_s.size() = %d: need >= 2 samples", S));
  }
  if (sensor_angles_rad.size() != S * static_cast<size_t>(J)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "sensor_angles_rad.size() = %d: must be sensor_timestamps_s.size() (%d) x joints (%d)",
        sensor_angles_rad.size(), S, J));
  }
  if (absl::Status s = ValidateTimestamps(mocap_timestamps_s, "mocap_timestamps_s"); !s.ok())
    return s;
  if (absl::Status s = ValidateTimestamps(sensor_timestamps_s, "sensor_timestamps_s"); !s.ok())
    return s;
  for (size_t i = 0; i < sensor_angles_rad.size(); ++i) {
    if (!std::isfinite(sensor_angles_rad[i])) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "sensor_angles_rad[%d][%d] = %g: must be finite", i / J, i % J, sensor_angles_rad[i]));
    }
  }

  // Frames whose time + d lies in the sensor span for every d in the window.
  const double lo_s = sensor_timestamps_s.front() - options.search_min_s;
  const double hi_s = sensor_timestamps_s.back() - options.search_max_s;
  const size_t g_lo = static_cast<size_t>(
      std::lower_bound(mocap_timestamps_s.begin(), mocap_timestamps_s.end(), lo_s) -
      mocap_timestamps_s.begin());
  const size_t g_end = static_cast<size_t>(
      std::upper_bound(mocap_timestamps_s.begin(), mocap_timestamps_s.end(), hi_s) -
      mocap_timestamps_s.begin());
  // The difference's half width in frames, from the median frame interval.
  std::vector<double> dt;
  for (size_t g = g_lo + 1; g < g_end; ++g)
    dt.push_back(mocap_timestamps_s[g] - mocap_timestamps_s[g - 1]);
  const double median_dt = dt.empty() ? 0 : Percentile(dt, 0.5);
  const int k =
      median_dt > 0
          ? std::max(1, static_cast<int>(std::lround(options.velocity_half_window_s / median_dt)))
          : 1;
  if (g_end <= g_lo + 2 * static_cast<size_t>(k) ||
      g_end - g_lo - 2 * static_cast<size_t>(k) < static_cast<size_t>(options.min_frames)) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "the mocap frames overlapping the sensor stream over the whole search window [%g, %g] s "
        "are too few (%d): need >= %d velocity frames",
        options.search_min_s, options.search_max_s, g_end > g_lo ? g_end - g_lo : 0,
        options.min_frames));
  }
  std::vector<double> base(mocap_timestamps_s.begin() + static_cast<std::ptrdiff_t>(g_lo),
                           mocap_timestamps_s.begin() + static_cast<std::ptrdiff_t>(g_end));
  VelocityCorrelation corr(sensor_timestamps_s,
                           MedianPrefilter(sensor_angles_rad, J, options.median_window), J,
                           std::move(base), k);
  const size_t V = corr.num_velocity_frames();

  // Marker velocities [f][j], NaN where either end is missing.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<double> vm(V * static_cast<size_t>(J), nan);
  for (size_t f = 0; f < V; ++f) {
    const size_t a = g_lo + f, b = g_lo + f + 2 * static_cast<size_t>(k);
    const double span = mocap_timestamps_s[b] - mocap_timestamps_s[a];
    if (!(span > 0)) continue;
    for (int j = 0; j < J; ++j) {
      const double x0 = marker_angles_rad(j, static_cast<Eigen::Index>(a));
      const double x1 = marker_angles_rad(j, static_cast<Eigen::Index>(b));
      if (std::isfinite(x0) && std::isfinite(x1)) vm[f * J + j] = (x1 - x0) / span;
    }
  }

  // Joint selection: enough marker frames and a sensor angle that moves.
  ClockOffsetEstimate e;
  const std::vector<double>& mid = corr.Read(0.5 * (options.search_min_s + options.search_max_s));
  double best_spread = 0;
  int best_spread_joint = 0;
  std::vector<uint8_t> frame_used(V, 0);
  for (int j = 0; j < J; ++j) {
    std::vector<double> angles;
    int64_t valid = 0;
    for (size_t f = 0; f < V; ++f) {
      if (std::isnan(vm[f * J + j])) continue;
      ++valid;
      angles.push_back(mid[(f + static_cast<size_t>(k)) * J + j]);
    }
    if (valid < options.min_frames) continue;
    const double spread = Percentile(angles, 0.95) - Percentile(angles, 0.05);
    if (spread > best_spread) best_spread = spread, best_spread_joint = j;
    if (spread < options.min_motion_rad) continue;
    e.joints_used.push_back(j);
    for (size_t f = 0; f < V; ++f) frame_used[f] |= !std::isnan(vm[f * J + j]);
  }
  if (e.joints_used.empty()) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "motion too small to estimate the clock offset: no joint with >= %d marker frames has a "
        "sensor-angle spread (5th-95th percentile) >= min_motion_rad = %g rad (largest: %g rad, "
        "joint %d)",
        options.min_frames, options.min_motion_rad, best_spread, best_spread_joint));
  }
  e.frames_used = std::count(frame_used.begin(), frame_used.end(), uint8_t{1});
  std::vector<double> sxx(J, 0);
  for (int j : e.joints_used)
    for (size_t f = 0; f < V; ++f)
      if (const double v = vm[f * J + j]; !std::isnan(v)) sxx[j] += v * v;

  // Mean over the used joints of the normalised velocity correlation at d.
  auto cost = [&](double d) {
    ++e.evaluations;
    const std::vector<double>& read = corr.Read(d);
    double total = 0;
    for (int j : e.joints_used) {
      double sxy = 0, syy = 0;
      for (size_t f = 0; f < V; ++f) {
        const double x = vm[f * J + j];
        if (std::isnan(x)) continue;
        const double y = corr.SensorVelocity(f, j, read);
        sxy += x * y;
        syy += y * y;
      }
      if (syy > 0 && sxx[j] > 0) total += sxy / std::sqrt(sxx[j] * syy);
    }
    return total / static_cast<double>(e.joints_used.size());
  };

  const int n = static_cast<int>(std::floor(
                    (options.search_max_s - options.search_min_s) / options.grid_step_s + 1e-9)) +
                1;
  std::vector<double> grid_d(n), grid_c(n);
  int best = 0;
  for (int i = 0; i < n; ++i) {
    grid_d[i] = options.search_min_s + i * options.grid_step_s;
    grid_c[i] = cost(grid_d[i]);
    if (grid_c[i] > grid_c[best]) best = i;
  }
  if (best == 0 || best == n - 1) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "the best clock offset lies on the edge of the search window [%g, %g] s (at %g s, "
        "correlation %.3f): the offset is probably outside it; widen the window",
        options.search_min_s, options.search_max_s, grid_d[best], grid_c[best]));
  }

  // Golden-section search for the maximum in the bracket around the grid peak.
  const double phi = 0.5 * (std::sqrt(5.0) - 1);
  double a = grid_d[best - 1], b = grid_d[best + 1];
  double x1 = b - phi * (b - a), x2 = a + phi * (b - a);
  double c1 = cost(x1), c2 = cost(x2);
  while (b - a > options.refine_tolerance_s) {
    if (c1 < c2) {
      a = x1, x1 = x2, c1 = c2;
      x2 = a + phi * (b - a), c2 = cost(x2);
    } else {
      b = x2, x2 = x1, c2 = c1;
      x1 = b - phi * (b - a), c1 = cost(x1);
    }
  }
  e.offset_s = 0.5 * (a + b);
  e.peak_correlation = cost(e.offset_s);
  const double h = 1e-3;
  e.curvature_per_s2 =
      (2 * e.peak_correlation - cost(e.offset_s + h) - cost(e.offset_s - h)) / (h * h);
  e.second_correlation = -1;
  for (int i = 0; i < n; ++i) {
    if (std::abs(grid_d[i] - e.offset_s) > options.second_peak_exclusion_s)
      e.second_correlation = std::max(e.second_correlation, grid_c[i]);
  }
  e.peak_ratio = e.second_correlation > 0 ? e.peak_correlation / e.second_correlation
                                          : std::numeric_limits<double>::infinity();
  if (e.peak_correlation < options.min_peak_correlation) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "no clear clock offset: the mean velocity correlation peaks at %.3f (offset %g s), below "
        "min_peak_correlation = %g",
        e.peak_correlation, e.offset_s, options.min_peak_correlation));
  }
  return e;
}

}  // namespace calib::align
