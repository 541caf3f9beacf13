// Estimation of the fixed offset between the sensor clock and the mocap clock
// (pipeline step 2; docs/formats.md §3: a fixed latency becomes an angle error
// proportional to joint speed, so it must be known to well under 1 ms).
//
// Inputs, per joint: angles from the markers on the mocap clock (noisy,
// occluded frames NaN) and the sensor stream converted to angles by some
// calibration (e.g. the manual jig tables, whose offsets and gains are a few
// degrees / percent off, and whose shape is off too). At the right offset d
// the marker angle is a fixed smooth function of the sensor angle read at
// frame time + d; at a wrong one it is not (the two differ by about
// d * angular velocity). So for a candidate d the sensor angles are read at
// every frame's time + d (linear interpolation after the median spike
// prefilter), and per joint a piecewise-linear function of the sensor angle
// (mapping_knots knots) is fitted by least squares to the marker angles; the
// cost is the mean over joints of the residual fraction
//   R_j(d) = SSE_j(d) / sum_f (marker_f - mean)^2,
// insensitive to any offset, gain or (piecewise-linear) shape error of the
// calibration.
// It is minimised over d in [search_min_s, search_max_s]: first on a grid,
// then by golden-section search on the continuous cost around the best grid
// point (the cost is smooth in d because mocap frames fall at all phases of
// the 1 kHz sensor grid). Frames are chosen once, so that every candidate sees
// the same frames.
//
// Why not correlate velocities: differencing amplifies the marker noise, and
// a calibration whose gain varies with the angle biases the velocity
// correlation peak whenever the motion is not time-symmetric (measured: 0.9 ms
// on the simulator). The residual's bias from a calibration shape error is a
// path integral of a function of the angle, which telescopes to ~0.
//
// Limits: the fit is plain least squares, so marker angles from ghost
// markers should be removed (NaN) first; the map is a function, so a sensor
// with hysteresis fits worse (the residual_fraction grows).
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
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "calib/thread_budget.h"

namespace calib::align {

struct ClockOffsetOptions {
  // Search window for offset_s (sensor clock - mocap clock). Default +-100 ms.
  double search_min_s = -0.100;
  double search_max_s = 0.100;
  // Coarse grid step; the minimum is then refined to refine_tolerance_s.
  // The cost's valley is tens of ms wide, so 4 ms cannot miss it (it was
  // 1 ms: 201 evaluations of the cost instead of 51, for the same minimum).
  // 10 us is 1/100 of the 1 ms the offset must be known to.
  double grid_step_s = 0.004;
  double refine_tolerance_s = 1e-5;
  // Knots of the per-joint piecewise-linear map from sensor angle to marker
  // angle, in [2, 64], placed at quantiles of the sensor angle. 16 follows a
  // jig table's shape error (its kinks included) closely, while 2 would only
  // absorb offset and gain; the map cannot absorb a time shift, whose effect
  // depends on the velocity, not the angle.
  int mapping_knots = 16;
  // Running median applied to the sensor stream first (ResampleOptions).
  int median_window = 3;
  // A joint is used only if its sensor angle moves: spread between the 5th
  // and 95th percentile over the frames used >= this (2 deg), and it has at
  // least min_frames frames with a marker angle.
  double min_motion_rad = 0.035;
  int64_t min_frames = 200;
  // Refuse an estimate whose mean residual fraction at the minimum exceeds
  // this: the map then explains < 90% of the marker angles' variance,
  // and the two streams do not match well enough to trust the minimum.
  double max_residual_fraction = 0.1;
  // The "second-best" offset is the best grid value farther than this from
  // the minimum (the confidence ratio compares the two).
  double second_best_exclusion_s = 0.020;
  // Names of marker_angles_rad's rows (e.g. "FFJ3"), for messages a user
  // reads; empty: rows are named by index. When set, one per row.
  std::vector<std::string> joint_names;

  // OK, or INVALID_ARGUMENT naming the field, its value and the rule.
  absl::Status Validate() const;
};

struct ClockOffsetEstimate {
  double offset_s = 0;  // sensor clock - mocap clock
  // Mean residual fraction R at offset_s (0 = perfect match) and the RMS of
  // the marker-angle residual over the joints used (about the marker angles'
  // noise when the match is good).
  double residual_fraction = 0;
  double residual_rms_rad = 0;
  // Best mean residual fraction farther than second_best_exclusion_s from
  // offset_s, and it / residual_fraction (large = sharp, unambiguous).
  double second_residual_fraction = 0;
  double sharpness_ratio = 0;
  // d^2 R / d offset^2 at the minimum, 1/s^2 (from R at offset_s +- 1 ms).
  double curvature_per_s2 = 0;
  std::vector<int> joints_used;  // row indices of marker_angles_rad
  int64_t frames_used = 0;       // frames with a marker angle on some used joint
  int evaluations = 0;           // cost evaluations (grid + refinement)
};

// marker_angles_rad: joints x mocap frames, on the mocap clock
// (mocap_timestamps_s), NaN where not estimated. sensor_angles_rad:
// [sample][joint] row-major on the sensor clock (sensor_timestamps_s), the
// same joints in the same order. Errors: INVALID_ARGUMENT for bad options,
// sizes, non-finite sensor values or times, unsorted times (naming the field
// and index); FAILED_PRECONDITION when the streams do not overlap over the
// search window for min_frames frames, when no joint moved enough ("motion
// too small to estimate the clock offset"), when the minimum lies on the edge of
// the search window (the offset is probably outside it), or when the
// residual fraction there exceeds max_residual_fraction. The coarse grid is
// scored in parallel on what `threads` can spare (null: the caller alone);
// the result does not depend on the number of threads.
absl::StatusOr<ClockOffsetEstimate> EstimateClockOffset(
    absl::Span<const double> mocap_timestamps_s, const Eigen::MatrixXd& marker_angles_rad,
    absl::Span<const double> sensor_timestamps_s, absl::Span<const double> sensor_angles_rad,
    const ClockOffsetOptions& options = {}, ThreadBudget* threads = nullptr);
// The same with the sensor angles stored as float: half the memory for a
// session-long stream (a 10-minute one is 115 MB as doubles); float's 1e-7
// relative precision is far below any sensor's resolution.
absl::StatusOr<ClockOffsetEstimate> EstimateClockOffset(
    absl::Span<const double> mocap_timestamps_s, const Eigen::MatrixXd& marker_angles_rad,
    absl::Span<const double> sensor_timestamps_s, absl::Span<const float> sensor_angles_rad,
    const ClockOffsetOptions& options = {}, ThreadBudget* threads = nullptr);

}  // namespace calib::align

#endif  // CALIB_CALIB_ALIGN_CLOCK_OFFSET_H_
