// Estimation of the fixed offset between the sensor clock and the mocap clock
// (pipeline step 2; FIELD-NOTES §3: a fixed latency becomes an angle error
// proportional to joint speed, so it must be known to well under 1 ms).
//
// Inputs, per joint: angles from the markers on the mocap clock (noisy,
// occluded frames NaN) and the sensor stream converted to angles by some
// calibration (e.g. the manual jig tables, whose offset and gain are a few
// degrees / percent off). The estimator therefore compares angular
// velocities, not angles: for a candidate offset d the sensor angles are read
// at each frame's time + d (linear interpolation, after the median spike
// prefilter), both signals go through the same central difference over
// +-velocity_half_window_s, and per joint the normalised correlation
//   rho_j(d) = sum_f v_marker * v_sensor / sqrt(sum v_marker^2 * sum v_sensor^2)
// is formed over the frames valid on both sides. Differencing removes any
// constant angle offset, normalisation any gain; the mean of rho_j over the
// joints used is maximised over d in [search_min_s, search_max_s]: first on a
// grid, then by golden-section search on the continuous cost around the best
// grid point (sub-sample: the cost is smooth in d, because mocap frames fall
// at all phases of the 1 kHz sensor grid). Frames are chosen once, so that
// every candidate offset sees the same frames (no jumps in the cost).
//
// Assumes each calibration has the right sign (sensor angles increase with
// the joint angle), which any usable manual calibration does.
//
// Example:
//   absl::StatusOr<ClockOffsetEstimate> e = EstimateClockOffset(
//       session.mocap_timestamps_s, marker_angles_rad,  // joints x frames
//       session.sensor_timestamps_s, sensor_angles_rad);  // [sample][joint]
//   if (e.ok()) offset_s = e->offset_s;  // sensor clock - mocap clock
#ifndef CALIB_CALIB_ALIGN_CLOCK_OFFSET_H_
#define CALIB_CALIB_ALIGN_CLOCK_OFFSET_H_

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"

namespace calib::align {

struct ClockOffsetOptions {
  // Search window for offset_s (sensor clock - mocap clock). Default +-100 ms.
  double search_min_s = -0.100;
  double search_max_s = 0.100;
  // Coarse grid step; the peak is then refined to refine_tolerance_s. The
  // velocity correlation peak is tens of ms wide, so 1 ms cannot miss it.
  double grid_step_s = 0.001;
  double refine_tolerance_s = 1e-6;
  // Half width of the central difference that turns angles into velocities.
  // 10 ms: long enough to average marker noise (0.2 deg over 20 ms is ~10
  // deg/s of velocity noise), short next to the motion's time scales.
  double velocity_half_window_s = 0.010;
  // Running median applied to the sensor stream first (ResampleOptions).
  int median_window = 3;
  // A joint is used only if its sensor angle moves: spread between the 5th
  // and 95th percentile over the frames used >= this (2 deg), and it has at
  // least min_frames valid velocity frames.
  double min_motion_rad = 0.035;
  int64_t min_frames = 200;
  // Refuse an estimate whose mean correlation at the peak is below this: the
  // streams then do not resemble each other enough to trust the peak.
  double min_peak_correlation = 0.3;
  // The "second-best" offset is the best grid value farther than this from
  // the peak (the confidence ratio compares the two).
  double second_peak_exclusion_s = 0.020;

  // OK, or INVALID_ARGUMENT naming the field, its value and the rule.
  absl::Status Validate() const;
};

struct ClockOffsetEstimate {
  double offset_s = 0;          // sensor clock - mocap clock
  double peak_correlation = 0;  // mean normalised velocity correlation at offset_s
  // Best mean correlation farther than second_peak_exclusion_s from the peak,
  // and peak_correlation / it (large = unambiguous; <= 0 second gives +inf).
  double second_correlation = 0;
  double peak_ratio = 0;
  // -d^2(correlation)/d(offset)^2 at the peak, 1/s^2 (sharpness; from a
  // parabola through the refined peak +- 1 ms).
  double curvature_per_s2 = 0;
  std::vector<int> joints_used;  // row indices of marker_angles_rad
  int64_t frames_used = 0;       // frames with a valid marker velocity (any used joint)
  int evaluations = 0;           // cost evaluations (grid + refinement)
};

// marker_angles_rad: joints x mocap frames, on the mocap clock
// (mocap_timestamps_s), NaN where not estimated. sensor_angles_rad:
// [sample][joint] row-major on the sensor clock (sensor_timestamps_s), the
// same joints in the same order. Errors: INVALID_ARGUMENT for bad options,
// sizes, non-finite sensor values or times, unsorted times (naming the field
// and index); FAILED_PRECONDITION when the streams do not overlap over the
// search window for min_frames frames, when no joint moved enough ("motion
// too small to estimate the clock offset"), when the peak lies on the edge of
// the search window (the offset is probably outside it), or when the peak
// correlation is below min_peak_correlation.
absl::StatusOr<ClockOffsetEstimate> EstimateClockOffset(
    absl::Span<const double> mocap_timestamps_s, const Eigen::MatrixXd& marker_angles_rad,
    absl::Span<const double> sensor_timestamps_s, absl::Span<const double> sensor_angles_rad,
    const ClockOffsetOptions& options = {});

}  // namespace calib::align

#endif  // CALIB_CALIB_ALIGN_CLOCK_OFFSET_H_
