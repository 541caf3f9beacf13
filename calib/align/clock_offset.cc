#include "calib/align/clock_offset.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "calib/align/interpolate_internal.h"
#include "calib/align/resample.h"
#include "calib/quantile.h"

namespace calib::align {
namespace {

absl::Status Bad(const char* field, double value, const char* rule) {
  return absl::InvalidArgumentError(
      absl::StrFormat("ClockOffsetOptions.%s = %g: %s", field, value, rule));
}

// The sensor stream (prefiltered) read at fixed frame times + d; fixed
// before the search so every candidate offset is scored on the same frames.
class SensorReader {
 public:
  // Reads `sensor_values` after the running median of median_window (a
  // filtered copy only when the window is > 1: the pipeline passes a stream
  // it filtered already, as large as the session).
  SensorReader(absl::Span<const double> sensor_t_s, absl::Span<const double> sensor_values,
               int median_window, int joints, std::vector<double> query_base_s)
      : sensor_t_s_(sensor_t_s),
        filtered_(median_window > 1 ? MedianPrefilter(sensor_values, joints, median_window)
                                    : std::vector<double>()),
        sensor_(median_window > 1 ? absl::Span<const double>(filtered_) : sensor_values),
        joints_(joints),
        base_s_(std::move(query_base_s)) {}
  // The same for a float stream (filtered, when it is, into doubles).
  SensorReader(absl::Span<const double> sensor_t_s, absl::Span<const float> sensor_values,
               int median_window, int joints, std::vector<double> query_base_s)
      : sensor_t_s_(sensor_t_s),
        filtered_(median_window > 1
                      ? MedianPrefilter(std::vector<double>(sensor_values.begin(), sensor_values.end()),
                                        joints, median_window)
                      : std::vector<double>()),
        sensor_(filtered_),
        sensor_float_(median_window > 1 ? absl::Span<const float>() : sensor_values),
        joints_(joints),
        base_s_(std::move(query_base_s)) {}

  // Per-thread buffers of Read.
  struct Scratch {
    std::vector<double> query_s;
    std::vector<double> read;
  };

  // Sensor angles at base + d: [frame][joint], in scratch->read. Threads
  // read concurrently, each with its own scratch.
  const std::vector<double>& Read(double d, Scratch* scratch) const {
    scratch->query_s.resize(base_s_.size());
    scratch->read.resize(base_s_.size() * static_cast<size_t>(joints_));
    for (size_t g = 0; g < base_s_.size(); ++g) scratch->query_s[g] = base_s_[g] + d;
    if (!sensor_float_.empty()) {
      internal::InterpolateSorted(sensor_t_s_, sensor_float_.data(), joints_,
                                  scratch->query_s.data(), scratch->query_s.size(),
                                  scratch->read.data(), nullptr);
    } else {
      internal::InterpolateSorted(sensor_t_s_, sensor_.data(), joints_, scratch->query_s.data(),
                                  scratch->query_s.size(), scratch->read.data(), nullptr);
    }
    return scratch->read;
  }

  size_t num_frames() const { return base_s_.size(); }

 private:
  absl::Span<const double> sensor_t_s_;
  std::vector<double> filtered_;
  absl::Span<const double> sensor_;
  absl::Span<const float> sensor_float_;  // when set, read instead of sensor_
  int joints_;
  std::vector<double> base_s_;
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
  if (mapping_knots < 2 || mapping_knots > 64)
    return Bad("mapping_knots", mapping_knots, "must be in [2, 64]");
  if (median_window < 1 || median_window > 15 || median_window % 2 == 0)
    return Bad("median_window", median_window, "must be odd and in [1, 15]");
  if (!std::isfinite(min_motion_rad) || min_motion_rad < 0)
    return Bad("min_motion_rad", min_motion_rad, "must be >= 0");
  if (min_frames < 10) return Bad("min_frames", static_cast<double>(min_frames), "must be >= 10");
  if (!std::isfinite(max_residual_fraction) || max_residual_fraction <= 0 ||
      max_residual_fraction > 1)
    return Bad("max_residual_fraction", max_residual_fraction, "must be in (0, 1]");
  if (!std::isfinite(second_best_exclusion_s) || second_best_exclusion_s < 0)
    return Bad("second_best_exclusion_s", second_best_exclusion_s, "must be >= 0");
  return absl::OkStatus();
}

namespace {

template <typename T>
absl::StatusOr<ClockOffsetEstimate> Estimate(absl::Span<const double> mocap_timestamps_s,
                                             const Eigen::MatrixXd& marker_angles_rad,
                                             absl::Span<const double> sensor_timestamps_s,
                                             absl::Span<const T> sensor_angles_rad,
                                             const ClockOffsetOptions& options,
                                             ThreadBudget* threads) {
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
  if (g_end <= g_lo || g_end - g_lo < static_cast<size_t>(options.min_frames)) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "the mocap frames overlapping the sensor stream over the whole search window [%g, %g] s "
        "are too few (%d): need >= %d",
        options.search_min_s, options.search_max_s, g_end > g_lo ? g_end - g_lo : 0,
        options.min_frames));
  }
  const size_t V = g_end - g_lo;
  std::vector<double> base(mocap_timestamps_s.begin() + static_cast<std::ptrdiff_t>(g_lo),
                           mocap_timestamps_s.begin() + static_cast<std::ptrdiff_t>(g_end));
  SensorReader reader(sensor_timestamps_s, sensor_angles_rad, options.median_window, J,
                      std::move(base));

  // Joint selection: enough marker frames and a sensor angle that moves.
  // Per used joint: its marker angles (centred) and the knots of the
  // sensor-to-marker map, all fixed for the search.
  struct Joint {
    int index = 0;
    std::vector<uint32_t> frames;  // into the frame window
    std::vector<double> marker;    // centred marker angles at those frames
    double sst = 0;
    std::vector<double> knots;  // sensor-angle knots of the mapping, increasing
  };
  ClockOffsetEstimate e;
  std::vector<Joint> used;
  SensorReader::Scratch mid_scratch;
  const std::vector<double>& mid =
      reader.Read(0.5 * (options.search_min_s + options.search_max_s), &mid_scratch);
  double best_spread = 0;
  int best_spread_joint = 0;
  std::vector<uint8_t> frame_used(V, 0);
  for (int j = 0; j < J; ++j) {
    Joint joint;
    joint.index = j;
    std::vector<double> angles;
    for (size_t f = 0; f < V; ++f) {
      const double m = marker_angles_rad(j, static_cast<Eigen::Index>(g_lo + f));
      if (!std::isfinite(m)) continue;
      joint.frames.push_back(static_cast<uint32_t>(f));
      joint.marker.push_back(m);
      angles.push_back(mid[f * J + j]);
    }
    if (static_cast<int64_t>(joint.frames.size()) < options.min_frames) continue;
    const double spread = RankQuantile(angles, 0.95) - RankQuantile(angles, 0.05);
    if (spread > best_spread) best_spread = spread, best_spread_joint = j;
    if (spread < options.min_motion_rad) continue;
    double mean_m = 0;
    for (double m : joint.marker) mean_m += m;
    mean_m /= static_cast<double>(joint.marker.size());
    for (double& m : joint.marker) {
      m -= mean_m;
      joint.sst += m * m;
    }
    if (!(joint.sst > 0)) continue;
    // Knots at quantiles, so that every segment holds data.
    std::sort(angles.begin(), angles.end());
    for (int q = 0; q < options.mapping_knots; ++q) {
      const double x = angles[static_cast<size_t>(q * static_cast<double>(angles.size() - 1) /
                                                  (options.mapping_knots - 1))];
      if (joint.knots.empty() || x > joint.knots.back() + 1e-9) joint.knots.push_back(x);
    }
    if (joint.knots.size() < 2) continue;
    for (uint32_t f : joint.frames) frame_used[f] = 1;
    e.joints_used.push_back(j);
    used.push_back(std::move(joint));
  }
  if (used.empty()) {
    const std::string joint = static_cast<int>(options.joint_names.size()) == J
                                  ? options.joint_names[best_spread_joint]
                                  : absl::StrCat("joint ", best_spread_joint);
    constexpr double kDeg = M_PI / 180;
    return absl::FailedPreconditionError(absl::StrFormat(
        "motion too small to estimate the clock offset: no joint with >= %d marker frames has a "
        "sensor-angle spread (5th-95th percentile) of at least %.2g deg (largest: %.2g deg, %s)",
        options.min_frames, options.min_motion_rad / kDeg, best_spread / kDeg, joint));
  }
  e.frames_used = std::count(frame_used.begin(), frame_used.end(), uint8_t{1});

  // Mean over the used joints of the mapping fit's residual fraction at d;
  // *sse_total (if given) gets the summed squared residual. The mapping is
  // piecewise linear in the sensor angle (hat basis on the joint's knots, end
  // segments extended), so its normal equations are tridiagonal.
  auto cost_with = [&](SensorReader::Scratch* scratch, double d, double* sse_total) {
    const std::vector<double>& read = reader.Read(d, scratch);
    double total = 0, sse_sum = 0;
    for (const Joint& joint : used) {
      const int K = static_cast<int>(joint.knots.size());
      Eigen::MatrixXd ata = Eigen::MatrixXd::Zero(K, K);
      Eigen::VectorXd atb = Eigen::VectorXd::Zero(K);
      for (size_t i = 0; i < joint.frames.size(); ++i) {
        const double x = read[joint.frames[i] * J + joint.index];
        const int seg = std::clamp(
            static_cast<int>(std::upper_bound(joint.knots.begin(), joint.knots.end(), x) -
                             joint.knots.begin()) -
                1,
            0, K - 2);
        const double w = (x - joint.knots[seg]) / (joint.knots[seg + 1] - joint.knots[seg]);
        const double m = joint.marker[i];
        ata(seg, seg) += (1 - w) * (1 - w);
        ata(seg, seg + 1) += (1 - w) * w;
        ata(seg + 1, seg + 1) += w * w;
        atb[seg] += (1 - w) * m;
        atb[seg + 1] += w * m;
      }
      ata.triangularView<Eigen::StrictlyLower>() = ata.transpose();
      // A tiny ridge keeps a knot that the shifted data left empty solvable.
      ata.diagonal().array() += 1e-12 * ata.trace();
      const Eigen::VectorXd coef = ata.ldlt().solve(atb);
      // SSE = sum m^2 - coef . A^T m at the least-squares solution.
      const double sse = std::max(0.0, joint.sst - coef.dot(atb));
      total += sse / joint.sst;
      sse_sum += sse;
    }
    if (sse_total != nullptr) *sse_total = sse_sum;
    return total / static_cast<double>(used.size());
  };
  SensorReader::Scratch scratch;
  auto cost = [&](double d, double* sse_total = nullptr) {
    ++e.evaluations;
    return cost_with(&scratch, d, sse_total);
  };

  const int n = static_cast<int>(std::floor(
                    (options.search_max_s - options.search_min_s) / options.grid_step_s + 1e-9)) +
                1;
  std::vector<double> grid_d(n), grid_c(n);
  for (int i = 0; i < n; ++i) grid_d[i] = options.search_min_s + i * options.grid_step_s;
  // The grid points are independent: scored in parallel, one scratch each.
  std::vector<SensorReader::Scratch> scratches(MaxWorkers(threads));
  ParallelFor(threads, n, [&](int worker, int64_t i) {
    grid_c[i] = cost_with(&scratches[worker], grid_d[i], nullptr);
  });
  e.evaluations += n;
  int best = 0;
  for (int i = 0; i < n; ++i) {
    if (grid_c[i] < grid_c[best]) best = i;
  }
  if (best == 0 || best == n - 1) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "the best clock offset lies on the edge of the search window [%g, %g] s (at %g s, "
        "residual fraction %.3g): the offset is probably outside it; widen the window",
        options.search_min_s, options.search_max_s, grid_d[best], grid_c[best]));
  }

  // Golden-section search for the minimum in the bracket around the grid one.
  const double phi = 0.5 * (std::sqrt(5.0) - 1);
  double a = grid_d[best - 1], b = grid_d[best + 1];
  double x1 = b - phi * (b - a), x2 = a + phi * (b - a);
  double c1 = cost(x1), c2 = cost(x2);
  while (b - a > options.refine_tolerance_s) {
    if (c1 > c2) {
      a = x1, x1 = x2, c1 = c2;
      x2 = a + phi * (b - a), c2 = cost(x2);
    } else {
      b = x2, x2 = x1, c2 = c1;
      x1 = b - phi * (b - a), c1 = cost(x1);
    }
  }
  e.offset_s = 0.5 * (a + b);
  double sse = 0;
  e.residual_fraction = cost(e.offset_s, &sse);
  int64_t residuals = 0;
  for (const Joint& joint : used) residuals += static_cast<int64_t>(joint.frames.size());
  e.residual_rms_rad = std::sqrt(sse / static_cast<double>(residuals));
  const double h = 1e-3;
  e.curvature_per_s2 =
      (cost(e.offset_s + h) + cost(e.offset_s - h) - 2 * e.residual_fraction) / (h * h);
  e.second_residual_fraction = std::numeric_limits<double>::infinity();
  for (int i = 0; i < n; ++i) {
    if (std::abs(grid_d[i] - e.offset_s) > options.second_best_exclusion_s)
      e.second_residual_fraction = std::min(e.second_residual_fraction, grid_c[i]);
  }
  e.sharpness_ratio = e.residual_fraction > 0 ? e.second_residual_fraction / e.residual_fraction
                                              : std::numeric_limits<double>::infinity();
  if (e.residual_fraction > options.max_residual_fraction) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "no clear clock offset: the best mean residual fraction is %.3g (offset %g s), above "
        "max_residual_fraction = %g",
        e.residual_fraction, e.offset_s, options.max_residual_fraction));
  }
  return e;
}

}  // namespace

absl::StatusOr<ClockOffsetEstimate> EstimateClockOffset(
    absl::Span<const double> mocap_timestamps_s, const Eigen::MatrixXd& marker_angles_rad,
    absl::Span<const double> sensor_timestamps_s, absl::Span<const double> sensor_angles_rad,
    const ClockOffsetOptions& options, ThreadBudget* threads) {
  return Estimate(mocap_timestamps_s, marker_angles_rad, sensor_timestamps_s, sensor_angles_rad,
                  options, threads);
}

absl::StatusOr<ClockOffsetEstimate> EstimateClockOffset(
    absl::Span<const double> mocap_timestamps_s, const Eigen::MatrixXd& marker_angles_rad,
    absl::Span<const double> sensor_timestamps_s, absl::Span<const float> sensor_angles_rad,
    const ClockOffsetOptions& options, ThreadBudget* threads) {
  return Estimate(mocap_timestamps_s, marker_angles_rad, sensor_timestamps_s, sensor_angles_rad,
                  options, threads);
}

}  // namespace calib::align
